"""The mission model shared by the truth (the SITL) and the agent (the companion); no I/O, no MAVLink."""
