"""The multi-machine topology on one machine: a zenoh router in its own process, two vehicles
(two SITLs with their own system ids and ports, two companions as zenoh clients of the router),
one `etgoa gcs --json` and a test subscriber, both clients of the router too."""
import json

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from tests.support.e2e import (
    DEMO,
    client_of,
    free_port,
    free_tcp_endpoint,
    tcp_open,
    wait_for,
    watch_client,
)

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)
VEHICLES = {"rover1": (1, 8), "rover2": (2, 0)}  # vehicle id -> (MAVLink system id, episode seed)


def _gcs_records(proc) -> list[dict]:
    out = []
    for line in proc.output().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass  # stderr lines share the file
    return out


def test_two_vehicles_through_a_router_side_by_side_in_one_gcs(procs):
    policies = spec_policies(SPEC)
    ep = free_tcp_endpoint()
    procs.router(ep)
    wait_for(lambda: tcp_open(ep), 30, "the router")
    gcs = procs.start("gcs", "gcs", "--zenoh-connect", ep, "--json")
    watch = watch_client(ep)
    try:
        companions = {}
        for vid, (sysid, seed) in VEHICLES.items():
            onboard, gcs_port = free_port(), free_port()
            companions[vid] = procs.companion(DEMO, onboard, vid, seed=seed, zenoh=client_of(ep), name=f"companion-{vid}")
            procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 10, sysid=sysid, seed=seed,
                       name=f"sitl-{vid}")
        # both feeds and both status queryables, through the router, while both episodes run
        wait_for(lambda: all(watch.of(v, "assessment") for v in VEHICLES), 40, "assessments from both vehicles")
        statuses = {v: wait_for(lambda v=v: watch.status(v), 10, f"{v}'s status") for v in VEHICLES}
        assert {v: s["vehicle"] for v, s in statuses.items()} == {v: v for v in VEHICLES}
        assert all(s["assessment"] and s["goal"] for s in statuses.values())
        assert watch.session.info.peers_zid() == [] and len(watch.session.info.routers_zid()) == 1

        for vid, proc in companions.items():
            assert proc.wait(60) == 0, proc.output()
        for vid in VEHICLES:  # (a companion's exit does not wait for its last feed messages to cross the router)
            watch.ended(vid, timeout=10)
        for vid, (sysid, seed) in VEHICLES.items():
            ref = run_episode(SPEC, policies, "etgoa", seed)
            got = [(a["step"], a["trigger"], a["chosen"]) for a in watch.of(vid, "assessment")]
            assert got == [(a.step, a.trigger, SPEC.goals[a.chosen].name) for a in ref.assessments], vid
            assert watch.events(vid)[-1]["kind"] == ("delivered" if ref.delivered else "broken")
            assert {t["vehicle"] for t in watch.of(vid, "telemetry")} == {vid}
        wait_for(lambda: all(watch.alive(v) == ["PUT", "DELETE"] for v in VEHICLES), 10, "both tokens withdrawn")

        # the one gcs run: both vehicles appeared, reported, answered its status query and left
        def seen():
            records = _gcs_records(gcs)
            return all(any(r["vehicle"] == v and r.get("alive") is False for r in records) for v in VEHICLES)
        wait_for(seen, 10, "the gcs seeing both vehicles leave")
        records = _gcs_records(gcs)
        for vid in VEHICLES:
            channels = {r["channel"] for r in records if r["vehicle"] == vid}
            assert {"alive", "status", "assessment", "telemetry", "event"} <= channels, (vid, channels)
        # side by side: both were live at once (each appeared before either left), both reporting
        alive = {vid: [i for i, r in enumerate(records) if r["vehicle"] == vid and r["channel"] == "alive"]
                 for vid in VEHICLES}
        came = {vid: next(i for i in alive[vid] if records[i]["alive"]) for vid in VEHICLES}
        left = {vid: next(i for i in alive[vid] if not records[i]["alive"]) for vid in VEHICLES}
        assert max(came.values()) < min(left.values())
        telemetry = {vid: [i for i, r in enumerate(records) if r["vehicle"] == vid and r["channel"] == "telemetry"]
                     for vid in VEHICLES}
        assert any(telemetry["rover1"][0] < i < telemetry["rover1"][-1] for i in telemetry["rover2"])
    finally:
        watch.close()
    assert gcs.stop() == 0
