"""The onboard companion over MAVLink, as parts: frames, plausibility, episode state, routing, the episode run,
actions, resync, reports, mission, loop.

`Companion` (loop.py) wires them, given its `CompanionSettings` (settings.py); `classify`
(frames.py) and the checks in plausibility.py are pure functions of what the vehicle reported,
unit-tested without sockets.
"""
from companion.live.frames import Frame, FrameKind, classify, hazard
from companion.live.loop import Companion
from companion.live.reports import severity_for
from companion.live.settings import CompanionSettings

__all__ = ["Companion", "CompanionSettings", "Frame", "FrameKind", "classify", "hazard", "severity_for"]
