"""How the companion leaves the vehicle when it is told to stop (SIGINT, SIGTERM): the operator's policy.

`hold` puts the vehicle in HOLD, `leave` changes nothing, and `auto` holds only a vehicle this
companion armed itself: one the operator armed is the operator's to stop, but one we set driving
must not drive on unsupervised because its companion went away. A "stopping" STATUSTEXT goes to
the ground stations first either way, so the operator knows the advice has ended.
"""
from __future__ import annotations

import logging

from companion.vehicle_link import LinkError
from etgoa_msgs.mavlink import etgoa as mav

log = logging.getLogger("etgoa.companion")

ON_STOP = ("auto", "hold", "leave")


def leave_vehicle(agent, policy: str, why: str) -> str:
    """Announce the stop and apply `policy`; returns what became of the vehicle, for the summary line."""
    hold = policy == "hold" or (policy == "auto" and agent.mission.armed_it)
    link = agent.link
    if not link.healthy():
        left = "not reached (link lost)"
    elif not hold:
        left = "left as it is"
    elif not link.vehicle.armed:
        left = "left as it is (disarmed)"
    else:
        left = "held"
    agent.reports.text(mav.MAV_SEVERITY_NOTICE, f"ETGOA companion stopping ({why}): vehicle {left}")
    if left == "held":
        try:
            agent.mission.hold()
        except LinkError as e:  # the text is out; the vehicle did not confirm HOLD
            left = f"not held ({e})"
            log.warning("on stop: %s", e)
    return left
