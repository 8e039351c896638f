"""Standard telemetry of the vehicle's state, sent on request or on each link's streams.

The message builders (sitl_sim.services.telemetry) take a plain Snapshot so that they know
nothing of the autopilot; this module is where the autopilot's state becomes that
snapshot, and where each link's StreamTable says which messages are due.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect
from sitl_sim.services import telemetry as tm
from sitl_sim.services.streams import StreamTable


class Telemetry:
    def __init__(self, autopilot, sensing, frame, links: list, outbox, *, sysid: int, now, t0: float, fault):
        self.ap = autopilot
        self.sensing = sensing
        self.frame = frame
        self.links = links
        self.outbox = outbox
        self.sysid = sysid
        self.now = now
        self.t0 = t0
        self.fault = fault  # text -> counted and logged: a telemetry bug must not stop the loop
        self.streams = {link: StreamTable(t0) for link in links}

    def snapshot(self) -> tm.Snapshot:
        ap, rover, frame = self.ap, self.ap.rover, self.frame
        cs = frame.cell_size_m
        north, east = rover.my * cs, rover.mx * cs
        lat, lon = frame.ned_to_latlon(north, east)
        hx, hy = ap.home_cell
        hlat, hlon = frame.cell_to_e7(hx, hy)
        speed = rover.speed_m_s()
        heading = rover.facing()
        seq, total, state, mmode = ap.mission.report()
        return tm.Snapshot(
            time_boot_ms=tm.time_boot_ms(self.now(), self.t0),
            lat_e7=round(lat * 1e7), lon_e7=round(lon * 1e7), alt_amsl_m=frame.origin_alt_m,
            north_m=north, east_m=east, vn=speed * rover.move[1], ve=speed * rover.move[0], heading_deg=heading,
            home_lat_e7=hlat, home_lon_e7=hlon, home_alt_m=frame.origin_alt_m,
            home_north_m=hy * cs, home_east_m=hx * cs, armed=ap.armed, moving=rover.move != (0, 0),
            mission_seq=seq, mission_total=total, mission_state=state, mission_mode=mmode,
            errors_comm=sum(l.stats.rx_bad + l.stats.rx_rejected for l in self.links), sysid=self.sysid)

    def message(self, msg_id: int):
        """The message a REQUEST_MESSAGE or a stream wants now, or None if we do not produce it."""
        if msg_id == dialect.MAVLINK_MSG_ID_HEARTBEAT:
            return self.ap.heartbeat()
        if msg_id == dialect.MAVLINK_MSG_ID_ETGOA_SENSOR:
            return self.sensing.bundle()[0]
        b = tm.BUILDERS.get(msg_id)
        return b(self.snapshot()) if b else None

    def announce(self, msg_id: int) -> None:
        """Send `msg_id` to every link now, as a change (home, mission progress) calls for."""
        self.outbox.send(self.message(msg_id))

    # -- streams
    def poll(self, now: float) -> None:
        for link, table in self.streams.items():
            for msg_id in table.due(now):
                try:
                    msg = self.message(msg_id)
                    if msg is not None:
                        link.send(msg)
                except Exception as e:  # one broken message must not silence the other streams
                    self.fault(f"error sending stream {msg_id}: {e!r}")

    def next_deadline(self) -> float:
        return min(t.next_deadline() for t in self.streams.values())

    def set_interval(self, link, msg_id: int, interval_us: float) -> bool:
        return self.streams[link].set_interval(msg_id, interval_us, self.now())

    def interval_us(self, link, msg_id: int) -> int:
        return self.streams[link].interval_us(msg_id)
