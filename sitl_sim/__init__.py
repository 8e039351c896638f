"""The software-in-the-loop rover: the truth world behind a MAVLink 2 autopilot (contract: docs/mavlink.md)."""
