"""Catching up with the vehicle after what the companion did not see: missed frames and a lost link.

Wherever frames may have been missed (real time) the companion asks the vehicle's mission
state (MISSION_CURRENT) before acting: the vehicle may have delivered meanwhile. When the link
comes back, the vehicle's next frame tells whether it is the same episode (then it must drive
our goal, in AUTO, armed) or a restarted vehicle (intake.py proves it; a new episode needs no
resync).
"""
from __future__ import annotations

import logging

from companion.live.episode_state import Episode
from companion.live.frames import ENDED, OVER
from companion.vehicle_link import LinkError
from etgoa_msgs.mavlink import etgoa as mav

log = logging.getLogger("etgoa.companion")

F = mav  # flag names read better as F.ETGOA_SENSOR_FLAGS_...


class Resync:
    def __init__(self, link, mission, actions, reports, operator):
        self.link = link
        self.operator = operator
        self.mission = mission
        self.actions = actions
        self.reports = reports
        self.was_healthy = False  # survives episodes: the link outlives a vehicle's restart

    def check_link(self, ep: Episode) -> None:
        healthy = self.link.healthy()
        if self.was_healthy and not healthy:
            # link events are not tied to a step (docs/feed.md): the last step handled goes in the detail
            self.reports.event("link_lost", None, last_step=ep.last_step, since_s=round(self.link.silent_for(), 2))
        elif healthy and not self.was_healthy and ep.core is not None:
            self.reports.event("link_restored", None, last_step=ep.last_step)
            self.reports.text(mav.MAV_SEVERITY_NOTICE, "ETGOA link restored")
            ep.resync_needed()  # with the vehicle's next frame, which tells whether it is the same episode
        self.was_healthy = healthy

    def check_missed(self, ep: Episode) -> bool:
        """Frames were missed (real time): before the core acts again, ask whether the vehicle
        delivered meanwhile (sets `delivered_goal`). False when it cannot be asked now (the link is
        down): the frame in hand is then left unhandled, and the next one asks again."""
        ep.missed_frames()
        if not self.link.healthy():
            return False
        try:
            goal = self.mission.delivered_meanwhile(ep)
        except LinkError as e:
            log.warning("mission state after missed frames: %s", e)
            return False
        ep.missed_checked(goal)
        return True

    def with_frame(self, ep: Episode, m) -> None:
        """After a link loss: the vehicle must drive our goal, in AUTO, armed (as far as the authority
        allows, and unless the operator took it meanwhile); then finish the step in hand.

        `m` is the vehicle's first frame since. In real time the vehicle may have finished while we
        were cut off (its frame says over, or its mission is complete): then nothing is driven and
        the frame, or the mission state, ends the episode. Lockstep waits for us: resync as ever.
        """
        ep.resync_started()
        if ep.outcome or ep.core is None:
            return
        realtime = not m.flags & F.ETGOA_SENSOR_FLAGS_LOCKSTEP
        try:
            if realtime:
                if not m.flags & ENDED:
                    ep.missed_checked(self.mission.delivered_meanwhile(ep), step=m.step)
                if m.flags & OVER or ep.delivered_goal is not None:
                    if ep.work is not None:
                        log.warning("step %d: the vehicle has finished; its pending actions are dropped",
                                    ep.work.obs.step)
                        ep.drop_work()
                    return
            # what the operator did meanwhile counts first: a vehicle taken out of our mode is not taken back
            self.operator.heed(ep, m.step, bool(m.flags & OVER))
            auth = self.operator.authority
            target = ep.core.goal  # the latest decision (confirmed or not)
            if auth.may_send(target):
                if self.mission.vehicle_goal() != target:
                    self.actions.send_goal(ep, target)
                ep.confirm_goal(target)
                auth.sent(target)
            if auth.may_drive():
                self.mission.ensure_driving(auth.may_arm)
            if ep.work is not None:
                self.actions.act(ep, ep.work)
        except LinkError as e:
            log.warning("resync: %s", e)
            ep.resync_failed(realtime)
