"""One small scripted episode told by the feed, for the story tests (fold, page, replay).

Goals A1-A3; assessments at steps 0 and 11 choose A3, the one at RETARGET chooses A2 (a goal
change, with its `goal_changed` event); the rover is delivered at A2 at END. Each step's
telemetry carries SI and evidence for two marginals, mode and armed, so the timelines have
something to draw; each assessment carries the chosen goal's forecast.
"""
from __future__ import annotations

RETARGET, END = 30, 40
GOALS = {"A1": (40, 20), "A2": (15, 39), "A3": (38, 46)}
MISSION = {"name": "story", "size": [50, 50], "start": [10, 10], "reach_radius": 1.5, "fov_radius": 8.0,
           "breaking_hits": 5, "goals": [{"name": n, "x": x, "y": y} for n, (x, y) in GOALS.items()],
           "si_threshold": {"craters": 0.05, "dust": 0.05}, "trigger": "evidence", "steps": 120}
CHOICES = {0: ("initial", "A3", None), 11: ("surprise", "A3", "A3"), RETARGET: ("outlook", "A2", "A3")}


def assessment(step: int) -> dict:
    trigger, chosen, previous = CHOICES[step]
    confs = {"A1": 0.05 + step / 200, "A2": 0.3 + step / 50, "A3": 0.8 - step / 60}
    goals = [{"name": n, "confidence": c, "label": "likely" if c >= 0.6 else "unlikely", "success_probability": c,
              "forecast": {"quantiles": [0.1, 0.5, 0.9], "hits": [0, 0, 1 if n == "A3" else 0],
                           "steps_to_goal": [8, 12, 18] if n == "A2" else [60, 70, 85], "rollouts": 200}}
             for n, c in confs.items()]
    return {"step": step, "trigger": trigger, "chosen": chosen, "previous": previous,
            "goal_changed": previous is not None and previous != chosen, "goals": goals, "rollouts": 200,
            "compute_ms": 5.0, "si": {"craters": 0.5, "dust": 0.5}}


def telemetry(step: int) -> dict:
    x, y = 10 + min(step, 5), 10 + step * 29 // END
    return {"step": step, "x": x, "y": y, "craters": step % 3, "dust": 0, "hits": 1 if step >= 20 else 0,
            "si": {"craters": 0.9 - step / 100, "dust": 0.5}, "evidence": {"craters": 1 + step / 10, "dust": 1.0},
            "mode": "HOLD" if step in (0, END) else "AUTO", "armed": step > 0, "mission_item": 1 if step < RETARGET else 2,
            "goal": CHOICES[max(s for s in CHOICES if s <= step)][1], "confidence": 0.7}


def script(last: int = END):
    """(channel, payload) in the companion's publication order (etgoa run's record) up to step `last`."""
    out = [("mission", dict(MISSION)), ("event", {"kind": "started", "step": 0, "detail": {"goal": "A3"}})]
    for step in range(last + 1):
        if step in CHOICES:  # the companion's order: the change event, the assessment, the step's telemetry
            if CHOICES[step][2] not in (None, CHOICES[step][1]):
                out.append(("event", {"kind": "goal_changed", "step": step,
                                      "detail": {"from": CHOICES[step][2], "to": CHOICES[step][1]}}))
            out.append(("assessment", assessment(step)))
        if step == END:
            out.append(("event", {"kind": "delivered", "step": END, "detail": {"goal": "A2", "hits": 1}}))
        out.append(("telemetry", telemetry(step)))
    return out
