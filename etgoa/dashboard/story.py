"""A vehicle's mission as a story: what the dashboard's timelines draw (docs/dashboard.md, "The story").

`Vehicle` (fleet.py) holds one `Story` and feeds it the telemetry, assessments and events it
has already read; `to_json()` is the state's "story" key. Kept here, apart from the fold of the
current state, because it is a different question: not "where is the rover now" but "what was
chosen when, what was predicted, what happened".

- `series`: per step, crater hits, SI and evidence per marginal (columns, one entry per step).
  At SERIES_KEPT steps every other entry is dropped and from then on only every second step is
  kept (the stride doubles again at the cap), so a run of any length keeps its whole span in a
  bounded state.
- `chosen`: the goal chosen at each assessment, from its step on (the segments of the thick line).
- `changes`: the goal changes, at the step they happened (an assessment whose choice differs from
  the one before, or a `goal_changed` event: the event covers assessments a late joiner missed).
- `forecasts`: per assessment, what the rollouts predicted for the chosen goal (crater hits at
  the end, steps to the goal; quantiles), from the goal entry's `forecast` (companions since
  issue 20) or, for older ones, the hits quantiles from the `crater_hits` outcome's pmf.
- `modes`, `items`: the transitions of flight mode / armed and of the mission item.
- `ended`: the episode's end (`delivered`, `broken`, `stopped` event), None while it runs.
"""
from __future__ import annotations

import collections
from typing import Any, Mapping

from etgoa.feed_values import MAX_GOALS_SHOWN, MAX_TEXT, evidence_levels, read_number

SERIES_KEPT = 1000  # steps of the SI / evidence / hits series (decimated beyond, see above)
STORY_KEPT = 500  # assessments' choices, forecasts and goal changes (as fleet.HISTORY_KEPT)
TRANSITIONS_KEPT = 200  # mode / armed and mission item changes
END_KINDS = ("delivered", "broken", "stopped")
QUANTILES = (0.1, 0.5, 0.9)


def _int(value: Any) -> int | None:
    number = read_number(value)
    return int(number) if number is not None and number == int(number) and abs(number) < 2 ** 53 else None


def _text(value: Any) -> str | None:
    return None if value is None else str(value)[:MAX_TEXT]


def _marginals(value: Any) -> dict:
    if not isinstance(value, Mapping):
        return {}
    return {str(k)[:MAX_TEXT]: read_number(v) for k, v in list(value.items())[:MAX_GOALS_SHOWN]}


def _drawn(value: float | None) -> float | None:
    """A series value as drawn: 4 significant digits (the feed has the exact one). Every state is
    encoded whole on every change, and the shortest repr of a full float is most of that cost."""
    return None if value is None else float(f"{value:.4g}")


def _triple(value: Any) -> list | None:
    """Three quantiles, finite and non-decreasing, else None."""
    if not isinstance(value, list) or len(value) != 3:
        return None
    q = [read_number(v) for v in value]
    return q if all(v is not None for v in q) and q[0] <= q[1] <= q[2] else None


def pmf_hits_quantiles(outcome: Any) -> list | None:
    """Crater-hit quantiles from the `crater_hits` outcome's pmf (class i = B - hits, worst first,
    so the hits of class i are len(pmf) - 1 - i): what an older companion's assessment says."""
    pmf = outcome.get("pmf") if isinstance(outcome, Mapping) else None
    if not isinstance(pmf, list) or not 1 < len(pmf) <= 1000:
        return None
    p = [read_number(v) for v in pmf]
    if any(v is None or v < 0 for v in p) or sum(p) <= 0:
        return None
    top = len(p) - 1
    by_hits = [p[top - h] / sum(p) for h in range(top + 1)]  # P(hits = h), h = 0..B
    out, total, h = [], 0.0, 0
    for level in QUANTILES:
        while h < top and total + by_hits[h] < level - 1e-12:
            total += by_hits[h]
            h += 1
        out.append(float(h))
    return out


def forecast_of(entry: Any) -> dict | None:
    """The chosen goal's forecast from its assessment entry: {hits, steps_to_goal, source}."""
    if not isinstance(entry, Mapping):
        return None
    given = entry.get("forecast")
    if isinstance(given, Mapping):
        hits, steps = _triple(given.get("hits")), _triple(given.get("steps_to_goal"))
        if hits or steps:
            return {"hits": hits, "steps_to_goal": steps, "source": "forecast"}
    outcomes = entry.get("outcomes")
    hits = pmf_hits_quantiles(outcomes.get("crater_hits")) if isinstance(outcomes, Mapping) else None
    return {"hits": hits, "steps_to_goal": None, "source": "pmf"} if hits else None


class Story:
    def __init__(self):
        self.clear()

    def clear(self) -> None:
        """A new episode (steps counting from 0 again)."""
        # the series as columns, kept as they will be sent (to_json runs on every change: no rebuild)
        self.steps: list[int] = []
        self.hits: list[int | None] = []
        self.si: dict[str, list] = {}
        self.evidence: dict[str, list] = {}
        self.stride = 1
        self.chosen: collections.deque = collections.deque(maxlen=STORY_KEPT)  # [step, goal]
        self.changes: dict[int, dict] = {}  # step -> {step, from, to, trigger}
        self.forecasts: collections.deque = collections.deque(maxlen=STORY_KEPT)
        self.modes: collections.deque = collections.deque(maxlen=TRANSITIONS_KEPT)  # [step, mode, armed]
        self.items: collections.deque = collections.deque(maxlen=TRANSITIONS_KEPT)  # [step, item]
        self.ended: dict | None = None

    # ---- what fleet.Vehicle hands over -------------------------------------------------------

    def telemetry(self, msg: Mapping) -> None:
        step = _int(msg.get("step"))
        if step is None:
            return
        if self.steps and self.steps[-1] == step:
            self._put(-1, step, msg)  # the same step again (a status reply): the newer reading
        elif not self.steps or step - self.steps[-1] >= self.stride:
            self._put(None, step, msg)
            if len(self.steps) > SERIES_KEPT:
                self.steps, self.hits = self.steps[::2], self.hits[::2]
                for columns in (self.si, self.evidence):
                    for name in columns:
                        columns[name] = columns[name][::2]
                self.stride *= 2
        mode, armed = _text(msg.get("mode")), msg.get("armed") if isinstance(msg.get("armed"), bool) else None
        if not self.modes or self.modes[-1][1:] != [mode, armed]:
            self.modes.append([step, mode, armed])
        item = _int(msg.get("mission_item"))
        if not self.items or self.items[-1][1] != item:
            self.items.append([step, item])

    def _put(self, at: int | None, step: int, msg: Mapping) -> None:
        """Write one step's values at index `at` (None: append), a column per marginal."""
        values = {"si": _marginals(msg.get("si")), "evidence": evidence_levels(msg.get("evidence"))}
        if at is None:
            self.steps.append(step)
            self.hits.append(_int(msg.get("hits")))
            for columns in (self.si, self.evidence):
                for column in columns.values():
                    column.append(None)
        else:
            self.hits[at] = _int(msg.get("hits"))
        for key, columns in (("si", self.si), ("evidence", self.evidence)):
            for name, value in values[key].items():
                if name not in columns:
                    if len(columns) >= MAX_GOALS_SHOWN:
                        continue
                    columns[name] = [None] * len(self.steps)
                columns[name][-1 if at is None else at] = _drawn(value)

    def assessment(self, step: int | None, msg: Mapping, goals: list) -> None:
        chosen = _text(msg.get("chosen"))
        if step is None or chosen is None:
            return
        before = self.chosen[-1][1] if self.chosen else _text(msg.get("previous"))
        if self.chosen and self.chosen[-1][0] == step:
            self.chosen.pop()
        self.chosen.append([step, chosen])
        if before is not None and before != chosen:
            self._change(step, before, chosen, _text(msg.get("trigger")))
        raw = next((g for g in msg.get("goals") if isinstance(g, Mapping) and g.get("name") == chosen), None) \
            if isinstance(msg.get("goals"), list) else None
        forecast = forecast_of(raw)
        p = next((g.get("success_probability") for g in goals if g.get("name") == chosen), None)
        if forecast is not None:
            if self.forecasts and self.forecasts[-1]["step"] == step:
                self.forecasts.pop()
            self.forecasts.append({"step": step, "goal": chosen, "p": p, **forecast})

    def event(self, kind: str | None, step: int | None, detail: Mapping) -> None:
        if kind == "goal_changed" and step is not None:
            before, after = _text(detail.get("from")), _text(detail.get("to"))
            if after is not None and step not in self.changes:
                self._change(step, before, after, None)
        elif kind in END_KINDS:
            self.ended = {"kind": kind, "step": step, "goal": _text(detail.get("goal")), "hits": _int(detail.get("hits"))}
        # a new episode is known by its steps counting from 0 again (clear()), not by `started`,
        # which a late status reply can deliver after the end it preceded

    def _change(self, step: int, before: str | None, after: str, trigger: str | None) -> None:
        self.changes[step] = {"step": step, "from": before, "to": after, "trigger": trigger}
        while len(self.changes) > STORY_KEPT:
            del self.changes[min(self.changes)]

    # ---- what the page gets ------------------------------------------------------------------

    def to_json(self) -> dict:
        return {"series": {"step": list(self.steps), "hits": list(self.hits),
                           "si": {n: list(v) for n, v in self.si.items()},
                           "evidence": {n: list(v) for n, v in self.evidence.items()}, "stride": self.stride},
                "chosen": list(self.chosen), "changes": [self.changes[s] for s in sorted(self.changes)],
                "forecasts": list(self.forecasts), "modes": list(self.modes), "items": list(self.items),
                "ended": self.ended}
