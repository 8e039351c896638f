"""The vehicle's MAVLink side, one service per module (contract: docs/mavlink.md).

etgoa.py is generated from etgoa.xml (ArduPilot's dialect plus the ETGOA_* sensing and
lockstep messages) by generate.py; clients import it as `sitl_sim.mavlink.etgoa`.
"""
