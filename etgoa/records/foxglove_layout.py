"""The Foxglove layout shipped as docs/foxglove-layout.json, made with foxglove-sdk's layout
types so that its panel configs are the ones Foxglove reads (regenerate: `python -m
etgoa.records.foxglove_layout docs/foxglove-layout.json`). Its topics are the record's and the
live bridge's (`/<vehicle>/<channel>`), so one layout opens both."""
from __future__ import annotations

import sys


def layout(vehicle: str = "rover1", goals=("A1", "A2", "A3")) -> str:
    from foxglove import layouts as fl

    t = f"/{vehicle}"
    tele, assess, belief = f"{t}/telemetry", f"{t}/assessment", f"{t}/belief"
    path_and_hazards = fl.PlotPanel(title="map: path (telemetry x/y) and believed hazards (cells)", config=fl.PlotConfig(
        x_axis_val="custom", x_axis_path=fl.PlotXAxisPath(value=f"{tele}.x"), show_legend=True,
        paths=[fl.PlotSeries(value=f"{tele}.y", x_value_path=f"{tele}.x", label="path", show_line=True),
               fl.PlotSeries(value=f"{belief}.hazards[:]{{kind==\"crater\"}}.y",
                             x_value_path=f"{belief}.hazards[:]{{kind==\"crater\"}}.x", label="craters (belief)",
                             show_line=False),
               fl.PlotSeries(value=f"{belief}.hazards[:]{{kind==\"dust\"}}.y",
                             x_value_path=f"{belief}.hazards[:]{{kind==\"dust\"}}.x", label="dust (belief)",
                             show_line=False)]))
    confidence = fl.PlotPanel(title="confidence per goal (at each assessment)", config=fl.PlotConfig(
        show_legend=True, min_y_value=0, max_y_value=1,
        paths=[fl.PlotSeries(value=f"{assess}.goals[:]{{name==\"{g}\"}}.confidence", label=g,
                             line_interpolation="step") for g in goals]
        + [fl.PlotSeries(value=f"{tele}.confidence", label="current goal", line_style="dashed")]))
    surprise = fl.PlotPanel(title="Surprise Index and evidence per step", config=fl.PlotConfig(
        show_legend=True,
        paths=[fl.PlotSeries(value=f"{tele}.si.{m}", label=f"SI {m}") for m in ("craters", "dust")]
        + [fl.PlotSeries(value=f"{tele}.evidence.{m}", label=f"evidence {m}", use_right_y_axis=True)
           for m in ("craters", "dust")]))
    states = fl.StateTransitionsPanel(title="goal, mode, events", config=fl.StateTransitionsConfig(
        show_points=True, paths=[fl.StateTransitionsSeries(value=f"{tele}.goal", label="goal"),
                                 fl.StateTransitionsSeries(value=f"{tele}.mode", label="mode"),
                                 fl.StateTransitionsSeries(value=f"{assess}.trigger", label="assessment trigger"),
                                 fl.StateTransitionsSeries(value=f"{t}/event.kind", label="event")]))
    events = fl.RawMessagesPanel(title="events (latest)", config=fl.RawMessagesConfig(topic_path=f"{t}/event"))
    left = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=2, content=path_and_hazards),
                                                        fl.SplitItem(content=events)])
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=confidence),
                                                         fl.SplitItem(content=surprise),
                                                         fl.SplitItem(content=states)])
    root = fl.SplitContainer(direction="row", items=[fl.SplitItem(content=left), fl.SplitItem(content=right)])
    return fl.Layout(content=root).to_json()


if __name__ == "__main__":
    text = layout()
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as f:
            f.write(text + "\n")
    else:
        print(text)
