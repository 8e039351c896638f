"""The onboard companion over MAVLink, as parts: frames, plausibility, episode state, reports, mission, loop.

`Companion` (loop.py) wires them; `classify` (frames.py) and the checks in plausibility.py are
pure functions of what the vehicle reported, unit-tested without sockets.
"""
from companion.live.frames import Frame, FrameKind, classify, hazard
from companion.live.loop import Companion
from companion.live.reports import severity_for

__all__ = ["Companion", "Frame", "FrameKind", "classify", "hazard", "severity_for"]
