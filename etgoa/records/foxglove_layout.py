"""Foxglove layouts for the record's and the live bridge's topics (`/<vehicle>/<channel>`), made
with foxglove-sdk's layout types so that their panel configs are the ones Foxglove reads.

A layout names its topics and goals, so one is made for what a run holds: `etgoa run` writes
DIR/foxglove-layout.json beside DIR/run.mcap (its vehicle, goals and monitored marginals, from
the record's `mission`), and

    python -m etgoa.records.foxglove_layout --record DIR/run.mcap OUT.json   # any record
    python -m etgoa.records.foxglove_layout --vehicle rover2 --goals B1,B2 OUT.json

makes one for any other (a record of several vehicles gets a tab per vehicle). docs/foxglove-layout.json
is the demo's (rover1, A1-A3: `python -m etgoa.records.foxglove_layout docs/foxglove-layout.json`).
The events are a Log panel on `/<vehicle>/log` (etgoa/records/event_log.py).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from etgoa.records.event_log import log_topic

DEMO_GOALS = ("A1", "A2", "A3")
MARGINALS = ("craters", "dust")


def vehicle_panel(vehicle: str, goals: Sequence[str], marginals: Sequence[str] = MARGINALS):
    """One vehicle's panels: map, confidence per goal, SI and evidence, state timeline, events as a log."""
    from foxglove import layouts as fl

    t = f"/{vehicle}"
    tele, assess, belief = f"{t}/telemetry", f"{t}/assessment", f"{t}/belief"
    path_and_hazards = fl.PlotPanel(title=f"{vehicle} map: path (telemetry x/y) and believed hazards (cells)",
                                    config=fl.PlotConfig(
        x_axis_val="custom", x_axis_path=fl.PlotXAxisPath(value=f"{tele}.x"), show_legend=True,
        paths=[fl.PlotSeries(value=f"{tele}.y", x_value_path=f"{tele}.x", label="path", show_line=True),
               fl.PlotSeries(value=f"{belief}.hazards[:]{{kind==\"crater\"}}.y",
                             x_value_path=f"{belief}.hazards[:]{{kind==\"crater\"}}.x", label="craters (belief)",
                             show_line=False),
               fl.PlotSeries(value=f"{belief}.hazards[:]{{kind==\"dust\"}}.y",
                             x_value_path=f"{belief}.hazards[:]{{kind==\"dust\"}}.x", label="dust (belief)",
                             show_line=False)]))
    confidence = fl.PlotPanel(title=f"{vehicle} confidence per goal (at each assessment)", config=fl.PlotConfig(
        show_legend=True, min_y_value=0, max_y_value=1,
        paths=[fl.PlotSeries(value=f"{assess}.goals[:]{{name==\"{g}\"}}.confidence", label=g,
                             line_interpolation="step") for g in goals]
        + [fl.PlotSeries(value=f"{tele}.confidence", label="current goal", line_style="dashed")]))
    surprise = fl.PlotPanel(title=f"{vehicle} Surprise Index and evidence per step", config=fl.PlotConfig(
        show_legend=True,
        paths=[fl.PlotSeries(value=f"{tele}.si.{m}", label=f"SI {m}") for m in marginals]
        + [fl.PlotSeries(value=f"{tele}.evidence.{m}", label=f"evidence {m}", use_right_y_axis=True)
           for m in marginals]))
    states = fl.StateTransitionsPanel(title=f"{vehicle} goal, mode, armed, events", config=fl.StateTransitionsConfig(
        show_points=True, paths=[fl.StateTransitionsSeries(value=f"{tele}.goal", label="goal"),
                                 fl.StateTransitionsSeries(value=f"{tele}.mode", label="mode"),
                                 fl.StateTransitionsSeries(value=f"{tele}.armed", label="armed"),
                                 fl.StateTransitionsSeries(value=f"{assess}.trigger", label="assessment trigger"),
                                 fl.StateTransitionsSeries(value=f"{t}/event.kind", label="event")]))
    events = fl.LogPanel(title=f"{vehicle} events", config=fl.LogConfig(topic_to_render=log_topic(vehicle),
                                                                      show_level=True, show_time=True))
    left = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=2, content=path_and_hazards),
                                                        fl.SplitItem(content=events)])
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=confidence),
                                                         fl.SplitItem(content=surprise),
                                                         fl.SplitItem(content=states)])
    return fl.SplitContainer(direction="row", items=[fl.SplitItem(content=left), fl.SplitItem(content=right)])


def layout(vehicle: str = "rover1", goals: Sequence[str] = DEMO_GOALS, marginals: Sequence[str] = MARGINALS) -> str:
    """The layout of one vehicle (the demo's by default), as JSON text."""
    from foxglove import layouts as fl

    return fl.Layout(content=vehicle_panel(vehicle, goals, marginals)).to_json()


def fleet_layout(vehicles: dict[str, tuple[Sequence[str], Sequence[str]]]) -> str:
    """vehicle -> (goals, marginals); one vehicle is `layout`'s, several get a tab each."""
    from foxglove import layouts as fl

    if len(vehicles) == 1:
        (name, (goals, marginals)), = vehicles.items()
        return layout(name, goals, marginals)
    tabs = [fl.TabItem(title=name, content=vehicle_panel(name, goals, marginals))
            for name, (goals, marginals) in sorted(vehicles.items())]
    return fl.Layout(content=fl.TabContainer(tabs=tabs)).to_json()


def record_vehicles(feed: Sequence[tuple[str, str, dict]]) -> dict[str, tuple[list[str], list[str]]]:
    """vehicle -> (goals, marginals) as the record says: the last `mission`'s goals and SI thresholds,
    else the goals the assessments named and the marginals the telemetry's SI named."""
    out: dict[str, tuple[list[str], list[str]]] = {}
    for vehicle, channel, payload in feed:
        goals, marginals = out.setdefault(vehicle, ([], []))
        if channel == "mission":
            named = [g.get("name") for g in payload.get("goals") or [] if isinstance(g, dict)]
            if named:
                goals[:] = [str(g) for g in named if g is not None]
            if isinstance(payload.get("si_threshold"), dict) and payload["si_threshold"]:
                marginals[:] = [str(m) for m in payload["si_threshold"]]
        elif channel == "assessment":
            goals.extend(str(g["name"]) for g in payload.get("goals") or []
                         if isinstance(g, dict) and g.get("name") is not None and str(g["name"]) not in goals)
        elif channel == "telemetry" and isinstance(payload.get("si"), dict):
            marginals.extend(str(m) for m in payload["si"] if str(m) not in marginals)
    return {v: (g, m or list(MARGINALS)) for v, (g, m) in out.items()}


def record_layout(path: str | Path) -> str:
    """The layout for the vehicles, goals and marginals of the MCAP record at `path`."""
    from etgoa.records.mcap_reader import read_record

    vehicles = record_vehicles(read_record(path).feed())
    if not vehicles:
        raise ValueError(f"{path}: no feed messages in the record: no vehicle to lay out")
    return fleet_layout(vehicles)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m etgoa.records.foxglove_layout", description=__doc__.split("\n")[0])
    p.add_argument("out", nargs="?", help="write the layout here (default: print it)")
    p.add_argument("--record", metavar="RUN.mcap", help="lay out the vehicles and goals of this record")
    p.add_argument("--vehicle", default="rover1")
    p.add_argument("--goals", default=",".join(DEMO_GOALS), help="comma-separated goal names (default A1,A2,A3)")
    args = p.parse_args(argv)
    try:
        text = record_layout(args.record) if args.record else layout(args.vehicle, args.goals.split(","))
    except (ValueError, RuntimeError) as exc:  # not a record, no feed in it, the records extra missing
        print(f"foxglove_layout: {exc}", file=sys.stderr)
        return 2
    if args.out:
        Path(args.out).write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
