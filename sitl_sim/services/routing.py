"""ArduPilot-style routing between the vehicle's links.

Every authentic received message (the dispatcher teaches no others: sitl_sim/dispatch.py)
teaches where its sender lives (system, component) -> link. A message is for the vehicle
when it has no target (HEARTBEAT, STATUSTEXT, NAMED_VALUE_*), targets system 0, or targets
this system with component 0 or ours. It is forwarded,
unchanged, to every other link when it is untargeted or broadcast, and to the links where
its target was seen when it is targeted elsewhere; never back where it came from.
"""
from __future__ import annotations


class Routes:
    def __init__(self, sysid: int, compid: int = 1):
        self.sysid, self.compid = sysid, compid
        self._seen: dict[tuple[int, int], object] = {}  # (sys, comp) -> link it was last heard on

    def learn(self, msg, link) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src != (self.sysid, self.compid):  # a looped-back copy of our own frame teaches nothing
            self._seen[src] = link

    def links_for(self, target_sys: int, target_comp: int) -> set:
        return {link for (s, c), link in self._seen.items()
                if s == target_sys and (target_comp == 0 or c == target_comp)}

    def decide(self, msg, from_link, all_links) -> tuple[bool, list]:
        """(handle locally?, links to forward to)."""
        tsys = getattr(msg, "target_system", None)
        if tsys is None or tsys == 0:
            return True, [l for l in all_links if l is not from_link]
        tcomp = getattr(msg, "target_component", 0) or 0
        local = tsys == self.sysid and tcomp in (0, self.compid)
        if tsys == self.sysid and tcomp == self.compid:
            return True, []
        return local, [l for l in self.links_for(tsys, tcomp) if l is not from_link]
