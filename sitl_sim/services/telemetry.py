"""Telemetry messages built from a plain snapshot of the vehicle (no world, no sockets).

`Snapshot` is everything the standard telemetry needs; `sensing_bundle` turns one grid
step's observation into the dialect's ETGOA_SENSOR + ETGOA_DETECTIONS and the three
NAMED_VALUE_INT counts every GCS can plot (names at most 10 characters).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

from etgoa_msgs.mavlink import etgoa as dialect

DETECTIONS_PER_MSG = 16
KIND_CODE = {"crater": dialect.ETGOA_HAZARD_KIND_CRATER, "dust": dialect.ETGOA_HAZARD_KIND_DUST}
NVI_CRATERS, NVI_DUST, NVI_HITS = b"CRATERS", b"DUST", b"HITS"

FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 official (FIRMWARE_VERSION_TYPE)
CAPABILITIES = (dialect.MAV_PROTOCOL_CAPABILITY_MISSION_INT | dialect.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | dialect.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | dialect.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | dialect.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


@dataclass
class Snapshot:
    time_boot_ms: int
    lat_e7: int
    lon_e7: int
    alt_amsl_m: float
    north_m: float  # measured local position at the spec origin
    east_m: float
    vn: float  # m/s
    ve: float
    heading_deg: float  # 0 north, 90 east
    home_lat_e7: int
    home_lon_e7: int
    home_alt_m: float
    home_north_m: float
    home_east_m: float
    armed: bool
    moving: bool
    mission_seq: int
    mission_total: int  # items after home; UINT16_MAX without a mission (the spec's convention)
    mission_state: int
    mission_mode: int
    errors_comm: int
    sysid: int


def time_boot_ms(now: float, t0: float) -> int:
    """time_boot_ms of a clock started at t0; wraps as the uint32 field does."""
    return int((now - t0) * 1000) & 0xFFFFFFFF


SENSORS = (dialect.MAV_SYS_STATUS_SENSOR_GPS | dialect.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | dialect.MAV_SYS_STATUS_SENSOR_3D_GYRO | dialect.MAV_SYS_STATUS_SENSOR_3D_ACCEL)


# health also carries GEOFENCE (not present, not enabled), as ArduPilot reports a fence that is not
# breached; without it MAVProxy announces "fence breach" on the first SYS_STATUS
HEALTH = SENSORS | dialect.MAV_SYS_STATUS_GEOFENCE


def sys_status(s: Snapshot):
    return dialect.MAVLink_sys_status_message(SENSORS, SENSORS, HEALTH, 100, 12600, -1, -1, 0,
                                             min(s.errors_comm, 65535), 0, 0, 0, 0)


def gps_raw_int(s: Snapshot):
    vel = math.hypot(s.vn, s.ve)
    return dialect.MAVLink_gps_raw_int_message(int(time.time() * 1e6), dialect.GPS_FIX_TYPE_3D_FIX, s.lat_e7, s.lon_e7,
                                              round(s.alt_amsl_m * 1000), 80, 120, round(vel * 100),
                                              round(s.heading_deg * 100) % 36000, 12)


def global_position_int(s: Snapshot):
    return dialect.MAVLink_global_position_int_message(
        s.time_boot_ms, s.lat_e7, s.lon_e7, round(s.alt_amsl_m * 1000), round((s.alt_amsl_m - s.home_alt_m) * 1000),
        round(s.vn * 100), round(s.ve * 100), 0, round(s.heading_deg * 100) % 36000)


def local_position_ned(s: Snapshot):
    return dialect.MAVLink_local_position_ned_message(s.time_boot_ms, s.north_m, s.east_m, 0.0, s.vn, s.ve, 0.0)


def attitude(s: Snapshot):
    yaw = math.radians(s.heading_deg)
    yaw = yaw - 2 * math.pi if yaw > math.pi else yaw
    return dialect.MAVLink_attitude_message(s.time_boot_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def vfr_hud(s: Snapshot):
    v = math.hypot(s.vn, s.ve)
    return dialect.MAVLink_vfr_hud_message(v, v, round(s.heading_deg) % 360, 50 if s.moving else 0, s.alt_amsl_m, 0.0)


def mission_current(s: Snapshot):
    return dialect.MAVLink_mission_current_message(s.mission_seq, s.mission_total, s.mission_state, s.mission_mode)


def system_time(s: Snapshot):
    return dialect.MAVLink_system_time_message(int(time.time() * 1e6), s.time_boot_ms)


def home_position(s: Snapshot):
    return dialect.MAVLink_home_position_message(
        s.home_lat_e7, s.home_lon_e7, round(s.home_alt_m * 1000), s.home_north_m, s.home_east_m, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6))


def extended_sys_state(s: Snapshot):
    return dialect.MAVLink_extended_sys_state_message(dialect.MAV_VTOL_STATE_UNDEFINED, dialect.MAV_LANDED_STATE_ON_GROUND)


def autopilot_version(s: Snapshot):
    return dialect.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x45544730 + s.sysid)


BUILDERS = {
    dialect.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    dialect.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    dialect.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    dialect.MAVLINK_MSG_ID_ATTITUDE: attitude,
    dialect.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    dialect.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    dialect.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    dialect.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}


def obstacle_distance(time_usec: int, ranges_cells, cell_size_m: float, max_cells: float, increment_deg: float):
    """OBSTACLE_DISTANCE of one rangefinder sweep (sitl_sim/rangefinder.py), body-mounted (BODY_FRD):
    ray 0 ahead, clockwise; centimetres, max_distance + 1 where nothing is within range."""
    max_cm = min(round(max_cells * cell_size_m * 100), 65533)
    cm = [max_cm + 1 if not math.isfinite(t) else min(round(t * cell_size_m * 100), max_cm) for t in ranges_cells]
    return dialect.MAVLink_obstacle_distance_message(time_usec, dialect.MAV_DISTANCE_SENSOR_LASER, cm,
                                                     round(increment_deg), 0, max_cm, increment_f=float(increment_deg),
                                                     angle_offset=0.0, frame=dialect.MAV_FRAME_BODY_FRD)


def sensing_bundle(time_boot_ms: int, obs, mx: float, my: float, flags: int, goal: int) -> list:
    """One step's sensing: ETGOA_SENSOR, its ETGOA_DETECTIONS chunks, the NAMED_VALUE_INT counts."""
    dets = obs.detections
    n = len(dets)
    out = [dialect.MAVLink_etgoa_sensor_message(time_boot_ms, obs.step, mx, my, obs.craters, obs.dust, obs.hits,
                                                n, flags, goal)]
    for first in range(0, n, DETECTIONS_PER_MSG):
        chunk = dets[first:first + DETECTIONS_PER_MSG]
        pad = DETECTIONS_PER_MSG - len(chunk)
        out.append(dialect.MAVLink_etgoa_detections_message(
            obs.step, n, first, len(chunk),
            [KIND_CODE[h.kind] for h in chunk] + [0] * pad,
            [h.x for h in chunk] + [0.0] * pad, [h.y for h in chunk] + [0.0] * pad,
            [h.r for h in chunk] + [0.0] * pad))
    out += [dialect.MAVLink_named_value_int_message(time_boot_ms, NVI_CRATERS, obs.craters),
            dialect.MAVLink_named_value_int_message(time_boot_ms, NVI_DUST, obs.dust),
            dialect.MAVLink_named_value_int_message(time_boot_ms, NVI_HITS, obs.hits)]
    return out
