"""What the companion tells others: STATUSTEXT to the vehicle's ground stations, the zenoh feed, the JSONL log.

One STATUSTEXT id counter (chunks of one text share an id); every feed message is built by
`feed_schema` (the envelope) and the log gets exactly what the feed publishes. Confidence also
goes out as NAMED_VALUE_FLOAT (`conf_<goal>` per goal, `conf` for the chosen one), which any
ground station can graph (MAVProxy `graph NAMED_VALUE_FLOAT[conf].value`, QGC's MAVLink Inspector):
at each assessment, and the latest values again at a steady rate (`confidence_hz`, 1 Hz by
default), because a graph of four points an episode shows nothing.
"""
from __future__ import annotations

import logging
import time

from etgoa_msgs import feed_schema as fs
from companion.core import AssessmentRecord
from companion.report_text import detail_report, short_report
from etgoa_msgs.mavlink import etgoa as mav
from etgoa_msgs.mavlink.statustext import statustext

log = logging.getLogger("etgoa.companion")


def severity_for(confidence: float) -> int:
    """INFO when delivery is likely, NOTICE about even, WARNING when unlikely."""
    if confidence >= 0.6:
        return mav.MAV_SEVERITY_INFO
    if confidence >= 0.4:
        return mav.MAV_SEVERITY_NOTICE
    return mav.MAV_SEVERITY_WARNING


def assessment_payload(rec: AssessmentRecord, names, changed: bool) -> dict:
    """An assessment's feed content (the envelope is feed_schema's)."""
    return {"step": rec.step, "trigger": rec.trigger, "si": rec.si, "evidence": rec.evidence,
            "goals": [g.as_dict() for g in rec.goals],
            "chosen": names[rec.chosen], "previous": None if rec.previous is None else names[rec.previous],
            "goal_changed": changed, "rollouts": rec.rollouts, "rollout_steps": rec.steps,
            "compute_ms": rec.compute_ms}


class Reports:
    def __init__(self, send, vehicle_id: str, names, feed=None, log_path: str | None = None,
                 confidence_hz: float = 1.0):
        self.send = send  # VehicleLink.send: STATUSTEXT goes to the vehicle, which relays it
        self.vehicle_id = vehicle_id
        self.names = names
        self.feed = feed
        # line-buffered: flushed per record; closed by close(), it outlives any with-block
        self.log_file = open(log_path, "a", buffering=1) if log_path else None  # noqa: SIM115
        self.text_id = 0
        self._belief_key = None
        self._t0 = time.monotonic()  # NAMED_VALUE_FLOAT.time_boot_ms: the companion's own uptime
        self.confidence_period = 1.0 / confidence_hz if confidence_hz > 0 else None
        self._values: list[tuple[str, float]] = []  # the latest assessment's NAMED_VALUE_FLOATs
        self._next_values = 0.0

    def text(self, severity: int, text: str) -> None:
        self.text_id = self.text_id % 65535 + 1
        for m in statustext(severity, text, self.text_id):
            self.send(m)

    def confidence(self, rec: AssessmentRecord) -> None:
        """NAMED_VALUE_FLOAT per goal (`conf_A1`: name cut to MAVLink's 10 characters) and `conf` for the chosen goal."""
        values = [(f"conf_{self.names[g.goal]}"[:10], float(g.confidence)) for g in rec.goals]
        values.append(("conf", float(rec.chosen_assessment.confidence)))
        self._values = values
        self._send_values(time.monotonic())

    def tick(self) -> None:
        """The latest confidence again when its period is due (`conf` last, one timestamp per batch)."""
        now = time.monotonic()
        if self.confidence_period is not None and self._values and now >= self._next_values:
            self._send_values(now)

    def _send_values(self, now: float) -> None:
        ms = int((now - self._t0) * 1000) & 0xFFFFFFFF
        for name, value in self._values:
            self.send(mav.MAVLink_named_value_float_message(ms, name.encode(), value))
        if self.confidence_period is not None:
            self._next_values = now + self.confidence_period

    def event(self, kind: str, step=None, **detail) -> None:
        log.info("event %s %s", kind, detail)
        if self.feed:
            self.feed.publish_event(kind, {"step": step, "detail": detail})

    def assessment(self, rec: AssessmentRecord, changed: bool) -> None:
        """The 50-character line (severity by confidence), the detail in chunks, the feed and the log."""
        g = rec.chosen_assessment
        self.text(severity_for(g.confidence), short_report(rec, self.names))
        self.text(mav.MAV_SEVERITY_INFO, detail_report(rec))
        msg = fs.envelope(self.vehicle_id, assessment_payload(rec, self.names, changed))
        if self.feed:
            self.feed.publish_assessment(msg)
        if self.log_file:
            self.log_file.write(fs.encode(msg) + "\n")  # strict JSON, numpy-safe, as published

    def telemetry(self, payload: dict) -> None:
        if self.feed:
            self.feed.publish_telemetry(payload)

    def mission(self, view) -> None:
        """The grid, goals, FOV and SI thresholds a map needs (once per episode; kept for late joiners)."""
        if self.feed:
            self.feed.publish_mission(fs.mission_payload(view))

    def belief(self, step: int, hazards) -> None:
        """The believed hazard map, published only when it changed (most steps it does not)."""
        key = (len(hazards), float(hazards.sum()) if len(hazards) else 0.0)
        if self.feed and key != self._belief_key:
            self._belief_key = key
            self.feed.publish_belief(fs.belief_payload(step, hazards))

    def close(self) -> None:
        if self.log_file:
            self.log_file.close()
            self.log_file = None
