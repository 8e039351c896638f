"""Specs that cannot break a run: files, limits, the declared schema, [truth], and the chunked map tables."""
from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from mission_specs.model.agent_view import AgentView
from mission_specs.model.kernel import Grid, MapTables
from mission_specs import SpecError, Vehicle, load_spec, parse_spec
from mission_specs.schema import (
    MAX_EVENTS,
    MAX_FILE_BYTES,
    Generator,
    Num,
    declared,
    keys_of,
)
from mission_specs.schema import Vehicle as SchemaVehicle
from sitl_sim.world import DeliveryWorld
from tests.support import DEMO

MIN = '[world]\nsize = [20, 20]\nstart = [1, 1]\n[[goals]]\nname = "G"\ncell = [15, 15]\n'


def problems(text: str) -> list[str]:
    with pytest.raises(SpecError) as e:
        parse_spec(text, "x.toml")
    return e.value.problems


# -- files


def test_a_device_is_refused_without_reading_it():
    assert problems_of_file("/dev/zero") == ["/dev/zero: <file>: not a regular file (a device, FIFO or socket), "
                                             "not a spec file"]


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)  # nobody writes: a blocking open would hang here
    assert problems_of_file(fifo) == [f"{fifo}: <file>: not a regular file (a device, FIFO or socket), "
                                      "not a spec file"]


def test_a_file_over_the_size_cap_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    big.write_bytes(MIN.encode() + b"#" * MAX_FILE_BYTES)
    assert problems_of_file(big) == [f"{big}: <file>: larger than {MAX_FILE_BYTES} bytes, too large for a spec file"]
    ok = tmp_path / "ok.toml"
    ok.write_bytes(MIN.encode() + b"#" * (MAX_FILE_BYTES - len(MIN) - 1) + b"\n")
    assert load_spec(ok).goals[0].name == "G"  # exactly at the cap still loads


def problems_of_file(path) -> list[str]:
    with pytest.raises(SpecError) as e:
        load_spec(path)
    return e.value.problems


# -- limits a bad-spec file cannot carry conveniently


def test_more_events_than_the_limit_is_one_problem():
    events = "".join(f'[[events]]\nstep = {k % 90 + 1}\naction = "remove"\nkinds = ["dust"]\n'
                     for k in range(MAX_EVENTS + 1))
    assert problems(MIN + "[episode]\nsteps = 90\n" + events) == [
        f"x.toml:9: events: {MAX_EVENTS + 1} events, more than the limit of {MAX_EVENTS}"]
    assert len(parse_spec(MIN + "[episode]\nsteps = 90\n" + events.split("[[events]]", 2)[1].join(
        ["[[events]]", ""]), "x.toml").events) == 1


def test_map_work_counts_cells_hazards_and_events():
    spec = MIN.replace("[20, 20]", "[300, 300]") + '[[hazards.generate]]\nkind = "uniform"\ncraters = 500\n'
    assert parse_spec(spec, "x.toml").hazards.count == 500  # 90000 x 500 x 1 = 4.5e7: allowed
    more = spec + '[[events]]\nstep = 5\naction = "remove"\nkinds = ["crater"]\n'
    assert problems(more) == ["x.toml:7: hazards: cells x hazards x (events + 1) = 90000 x 500 x 2 = 90000000, "
                              "more than the limit of 50000000 (the per-cell map tables)"]


def test_a_huge_integer_is_a_range_problem_not_an_overflow():
    assert problems(MIN + "[vehicle]\nfov_radius = 99999999999999999999\n") == [
        "x.toml:8: vehicle.fov_radius: must be <= 1000, got 99999999999999999999"]
    assert problems(MIN + "[hazards]\ncraters = [[1" + "0" * 400 + ", 1, 2]]\n") == [
        "x.toml:8: hazards.craters[0]: centre lies outside the 20x20 grid"]


# -- the schema declares every field once


def test_every_number_has_a_finite_range():
    for cls in (SchemaVehicle, Generator):
        for f in declared(cls):
            c = f.metadata["check"]
            if isinstance(c, Num):
                assert np.isfinite(c.lo) and np.isfinite(c.hi) and c.lo <= c.hi, f.name


def test_allowed_keys_come_from_the_declarations():
    assert keys_of(SchemaVehicle) == {f.name for f in dataclasses.fields(SchemaVehicle)}
    assert "keep_clear" in keys_of(Generator)
    assert problems(MIN + "[vehicle]\nfov_radiu = 3\n") == ['x.toml:8: vehicle.fov_radiu: unknown field '
                                                       '(did you mean "fov_radius"?)']


# -- [truth]


TRUTH = MIN + "[vehicle]\naction_noise = 0.1\n[truth]\naction_noise = 0.3\ndust_slip = 0.9\ndust_position_noise_m = 2.5\n"


def test_truth_overrides_the_vehicle_for_the_truth_only():
    s = parse_spec(TRUTH, "x.toml")
    assert s.vehicle == Vehicle()  # the agent's model: [vehicle] alone
    assert s.truth_vehicle == Vehicle(action_noise=0.3, dust_slip=0.9, dust_position_noise_m=2.5)
    plain = parse_spec(MIN, "x.toml")
    assert plain.truth is None and plain.truth_vehicle is plain.vehicle


def test_an_agent_view_has_no_truth_parameters_and_no_events():
    s = parse_spec(TRUTH + '[[events]]\nstep = 3\naction = "add"\ncraters = [[5, 5]]\n', "x.toml")
    view = AgentView.of(s)
    names = {f.name for f in dataclasses.fields(view)}
    assert not names & {"truth", "truth_vehicle", "events"}
    assert not hasattr(view, "truth_vehicle") and not hasattr(view, "events")
    assert view.vehicle == s.vehicle != s.truth_vehicle


def test_the_truth_world_moves_with_the_truth_vehicle():
    spec = load_spec(DEMO)
    pol = np.zeros((len(spec.goals), spec.world.width * spec.world.height), np.int8)

    def cells(s):
        w = DeliveryWorld(s, pol)
        w.reset(3)
        return [w.step(0).x for _ in range(30) if not w.done]

    noisy = dataclasses.replace(spec, truth=dataclasses.replace(spec.vehicle, action_noise=1.0))
    model_noisy = dataclasses.replace(spec, vehicle=dataclasses.replace(spec.vehicle, action_noise=1.0),
                                      truth=spec.vehicle)
    assert cells(model_noisy) == cells(spec)  # the agent's model does not move the truth
    assert cells(noisy) != cells(spec)


# -- MapTables in blocks


def _unchunked(grid: Grid, hazards: np.ndarray, fov: float):
    """The one-matrix build the chunked one must reproduce bit for bit."""
    xy = grid.cell_xy()
    d = np.sqrt(((xy[:, None, :] - hazards[None, :, :2]) ** 2).sum(axis=2))
    k = hazards[:, 3].astype(int)
    inside, view = d < hazards[:, 2], d <= hazards[:, 2] + fov
    return (inside[:, k == 0].any(axis=1), inside[:, k == 1].any(axis=1),
            view[:, k == 0].sum(axis=1).astype(np.int32), view[:, k == 1].sum(axis=1).astype(np.int32))


@pytest.mark.parametrize("chunk", [1, 97, 1 << 21])
def test_map_tables_in_blocks_are_bit_identical(monkeypatch, chunk):
    rng = np.random.default_rng(11)
    grid, k = Grid(37, 53), 300
    hz = np.column_stack([rng.uniform(0, 37, k), rng.uniform(0, 53, k), rng.uniform(0.3, 4, k), rng.integers(0, 2, k)])
    monkeypatch.setattr(MapTables, "CHUNK_ELEMENTS", chunk)
    t = MapTables.build(grid, hz, 7.5)
    for got, want in zip((t.in_crater, t.in_dust, t.craters_fov, t.dust_fov), _unchunked(grid, hz, 7.5)):
        assert got.dtype == want.dtype and np.array_equal(got, want)
