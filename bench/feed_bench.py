"""Zenoh feed latency: publish-to-subscriber p50 / p99 on loopback (scripts/bench calls `run`).

A `Feed` publishes telemetry in this process; a ground-station-like subscriber in a separate
process (spawned, so it has its own interpreter and zenoh runtime, as the gcs does) decodes
each message and notes when it arrived. Both read CLOCK_MONOTONIC, shared by the processes of
one machine, so the latency is measured from before `publish_telemetry` is called to after the
subscriber has the decoded JSON. Two topologies: peer to peer, and both as clients of a
router-mode session (the multi-machine layout, here on one machine).

    python -m bench.feed_bench [--messages N] [--rate HZ]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time

TARGET_P99_MS = 5.0


def _subscriber(config_args: dict, ready, done, conn) -> None:
    """Child process: collect (seq, arrival - sent) for every telemetry message."""
    import zenoh

    from etgoa_msgs.feed_schema import decode
    from etgoa_msgs.zenoh_config import make_config

    session = zenoh.open(make_config(**config_args))
    latencies: dict[int, int] = {}

    def on_sample(sample: zenoh.Sample) -> None:
        msg = decode(sample.payload.to_bytes())
        now = time.monotonic_ns()
        if msg and "bench_seq" in msg:
            latencies[msg["bench_seq"]] = now - msg["bench_sent_ns"]
    sub = session.declare_subscriber("etgoa/bench/telemetry", on_sample)
    ready.set()
    done.wait(120)
    time.sleep(0.2)  # the last messages in flight
    sub.undeclare()
    session.close()
    conn.send(latencies)
    conn.close()


def measure(topology: str, messages: int = 3000, rate_hz: float = 1000.0) -> dict:
    """Latency figures for `messages` telemetry messages at `rate_hz` over `topology` (peer|router)."""
    from companion.feed import Feed
    from etgoa_msgs.zenoh_config import embedded_router, make_config
    from etgoa_msgs.ports import free_tcp_endpoint

    ctx = mp.get_context("spawn")  # zenoh is not fork-safe: the child opens its own session
    router = None
    if topology == "router":
        router = embedded_router()
        pub_config = make_config("client", connect=[router.endpoint])
        sub_args = {"mode": "client", "connect": [router.endpoint]}
    else:
        endpoint = free_tcp_endpoint()
        pub_config = make_config("peer", listen=[endpoint])
        sub_args = {"mode": "peer", "connect": [endpoint]}
    feed = Feed(pub_config, "bench")
    ready, done = ctx.Event(), ctx.Event()
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_subscriber, args=(sub_args, ready, done, child), daemon=True)
    proc.start()
    try:
        if not ready.wait(30):
            raise RuntimeError("the bench subscriber did not start")
        time.sleep(0.5)  # let the link and the subscription declaration settle
        telemetry = {"step": 0, "x": 3, "y": 4, "lat": 0.00027, "lon": 0.00036, "craters": 1, "dust": 2,
                     "hits": 0, "si": {"craters": 0.0213, "dust": 0.1042}, "mode": "AUTO", "mission_item": 2,
                     "goal": "A2", "confidence": 0.8312}
        period = 1.0 / rate_hz
        call_ns = []
        start = time.perf_counter()
        for seq in range(messages):
            wait = start + seq * period - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            sent = time.monotonic_ns()
            feed.publish_telemetry({**telemetry, "step": seq, "bench_seq": seq, "bench_sent_ns": sent})
            call_ns.append(time.monotonic_ns() - sent)
        done.set()
        if not parent.poll(30):
            raise RuntimeError("the bench subscriber did not report")
        latencies = parent.recv()
    finally:
        done.set()
        proc.join(10)
        if proc.is_alive():
            proc.kill()
        feed.close()
        if router is not None:
            router.close()
    values = sorted(latencies.values())
    calls = sorted(call_ns)
    return {
        "messages": messages, "rate_hz": rate_hz, "received": len(values), "lost": messages - len(values),
        "p50_ms": _quantile(values, 0.50) / 1e6, "p99_ms": _quantile(values, 0.99) / 1e6,
        "max_ms": (values[-1] / 1e6) if values else float("nan"),
        "publish_call_p50_us": _quantile(calls, 0.50) / 1e3, "publish_call_p99_us": _quantile(calls, 0.99) / 1e3,
    }


def _quantile(sorted_values: list[int], q: float) -> float:
    if not sorted_values:
        return float("nan")
    return float(sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))])


def run(report: dict, messages: int = 3000, rate_hz: float = 1000.0) -> None:
    """Add `report["feed"]`: flat figures per topology (`peer_p99_ms`, `router_p50_ms`, ...)."""
    figures: dict = {"target_p99_ms": TARGET_P99_MS, "messages": messages, "rate_hz": rate_hz}
    for topology in ("peer", "router"):
        result = measure(topology, messages, rate_hz)
        for name in ("p50_ms", "p99_ms", "max_ms", "lost", "publish_call_p50_us", "publish_call_p99_us"):
            figures[f"{topology}_{name}"] = result[name]
        figures[f"{topology}_meets_target"] = result["p99_ms"] < TARGET_P99_MS
    report["feed"] = figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.feed_bench", description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=3000)
    parser.add_argument("--rate", type=float, default=1000.0, help="messages per second (default 1000)")
    args = parser.parse_args(argv)
    report: dict = {}
    run(report, args.messages, args.rate)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
