"""`etgoa fleet`'s flags and its rovers' numbering, without starting a fleet."""
from __future__ import annotations

import pytest

from etgoa.cli import main
from etgoa.fleet_rovers import MAX_ROVERS, parse_outcome, seed_of, udp_bound


@pytest.mark.parametrize("flags, said", [
    (["--rovers", "0"], "--rovers must be 1.."), ([ "--rovers", str(MAX_ROVERS + 1)], "--rovers must be 1.."),
    (["--episodes", "-1"], "--episodes must be >= 0"), (["--speedup", "0"], "--speedup > 0"),
])
def test_bad_flags_are_one_line_and_exit_2(tmp_path, capsys, flags, said):
    assert main(["fleet", "demo", "--out", str(tmp_path / "rec"), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("etgoa fleet: ") and said in err[0]
    assert not (tmp_path / "rec").exists()


def test_a_spec_that_is_not_there_is_refused(tmp_path, capsys):
    assert main(["fleet", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "rec")]) == 2
    assert "nope.toml" in capsys.readouterr().err


def test_every_episode_of_a_fleet_has_its_own_seed():
    seeds = [seed_of(100, k, j, 7) for k in range(1, 8) for j in range(30)]
    assert len(set(seeds)) == len(seeds) and min(seeds) == 100
    assert [seed_of(0, k, 0, 3) for k in (1, 2, 3)] == [0, 1, 2] and seed_of(0, 1, 1, 3) == 3


def test_the_companions_outcome_line_is_read():
    line = "outcome: broken at A1 after step 58, 5 assessments; not believed: 0 malformed, 0 implausible"
    assert parse_outcome(line) == {"outcome": "broken", "goal": "A1", "step": 58, "assessments": 5}
    assert parse_outcome("outcome: delivered at A2 after step 34, 1 assessment")["assessments"] == 1
    assert parse_outcome("outcome: stopped before the vehicle appeared") is None and parse_outcome("") is None


def test_a_listening_udp_port_is_seen_without_binding_it():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert udp_bound(port)
    assert not udp_bound(port)
