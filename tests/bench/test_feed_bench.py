"""bench.feed_bench.run: the figures scripts/bench prints, on a short run."""
from __future__ import annotations

import math

from bench import feed_bench


def test_run_adds_latency_figures_for_both_topologies():
    report: dict = {"other": 1}
    feed_bench.run(report, messages=300, rate_hz=500.0)
    figures = report["feed"]
    assert report["other"] == 1 and figures["target_p99_ms"] == 5.0 and figures["messages"] == 300
    for topology in ("peer", "router"):
        p50, p99 = figures[f"{topology}_p50_ms"], figures[f"{topology}_p99_ms"]
        assert math.isfinite(p50) and 0 < p50 <= p99 <= figures[f"{topology}_max_ms"]
        assert p50 < 50  # loopback: well under a frame, even on a loaded machine
        assert 0 <= figures[f"{topology}_lost"] < 150
        assert 0 < figures[f"{topology}_publish_call_p50_us"] <= figures[f"{topology}_publish_call_p99_us"]
        assert figures[f"{topology}_meets_target"] == (p99 < 5.0)
