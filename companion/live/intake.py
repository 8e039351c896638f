"""Which ETGOA_SENSOR frames the companion believes at all, before any frame is assembled or decided on.

No single frame decides: a frame out of the documented ranges is `malformed`; a frame from
another component, an episode's first frame not yet borne out by a second, a restart claim
without the vehicle's own evidence (RestartWitness) and a next step that contradicts the
history, and counts that no field of view holds are not acted on (the refused ones are counted as `implausible`). Every refusal is
counted in `rejected` and logged with its reason.
"""
from __future__ import annotations

import logging
from collections import Counter

from companion.live import plausibility as pl
from companion.live.episode_state import Episode, RestartWitness
from companion.live.frames import FrameKind, classify
from companion.vehicle_link import AUTOPILOT_COMPID

log = logging.getLogger("etgoa.companion")


class Intake:
    def __init__(self, limits: pl.Limits, link):
        self.limits = limits
        self.link = link  # its clock and the vehicle's heartbeat state: the restart evidence
        self.rejected: Counter = Counter()  # "malformed" | "implausible"
        self.witness: RestartWitness | None = None

    def reject(self, what: str, m, why: str) -> None:
        self.rejected[what] += 1
        log.warning("%s from system %s not believed (%s): %s", m.get_type(), m.get_srcSystem(), what, why)

    def admit(self, ep: Episode, m) -> tuple[FrameKind | None, bool]:
        """(what the frame is, or None when it is not acted on; True when it proved a restart)."""
        why = pl.out_of_range(m, self.limits)
        if why:
            self.reject("malformed", m, why)  # never the process: drop the frame
            return None, False
        why = pl.counts_implausible(m)
        if why:
            self.reject("implausible", m, why)
            return None, False
        if m.get_srcComponent() != AUTOPILOT_COMPID:
            self.reject("implausible", m, f"component {m.get_srcComponent()} is not the autopilot")
            return None, False
        if not ep.witnessed:  # one frame never starts (or ends) an episode: a second must bear it out
            if ep.first is None or not pl.bears_out(m, ep.first, self.limits):
                ep.hold_first(m)
                return None, False
            ep.bear_out()
        kind = classify(m.step, m.time_boot_ms, ep.last_step, ep.vehicle_ms)
        if kind == FrameKind.LATE_DUPLICATE:
            return None, False
        if kind.restart:
            return (kind, True) if self._restart_proven(m) else (None, False)
        if self.witness is not None:
            self.reject("implausible", m, "a restart claim the vehicle's current episode contradicts")
            self.witness = None
        if kind == FrameKind.NEXT and ep.core is not None:
            why = pl.inconsistent(m, ep.history, self.limits)
            if why:
                self.reject("implausible", m, why)
                return None, False
        return kind, False

    def _restart_proven(self, m) -> bool:
        wt = self.witness
        if wt is not None and wt.same_claim(m.step, m.time_boot_ms):
            wt.frames += 1
        else:
            if wt is not None:
                self.reject("implausible", m, "a restart claim its own next frame did not bear out")
            wt = self.witness = RestartWitness(m.step, m.time_boot_ms, self.link.clock())
        if not wt.proven(self.link.vehicle.last_heartbeat, self.link.vehicle.armed):
            return False
        self.witness = None
        return True
