"""The vehicle's MAVLink services, one per module (contract: docs/mavlink.md).

The dialect and the link layer they speak through are shared with the companion and live
in `etgoa_msgs.mavlink`.
"""
