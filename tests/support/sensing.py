"""Helpers for the sensing tests: hazard map files, and the MAVSDK test vehicle as a process."""
from __future__ import annotations

import json
from pathlib import Path

from etgoa.model.hazards import KIND_NAME
from tests.support import PYTHON


def map_file(path: Path, hazards) -> Path:
    """Write a `etgoa.hazard_map/1` JSON file of (x, y, r, kind) rows."""
    rows = [{"kind": KIND_NAME[int(k)], "x": float(x), "y": float(y), "r": float(r)} for x, y, r, k in hazards]
    path.write_text(json.dumps({"schema": "etgoa.hazard_map/1", "hazards": rows}, indent=1))
    return path


def wall(y: int, x0: int, x1: int, r: float = 1.5, every: int = 2) -> list[tuple[float, float, float, int]]:
    """A row of craters across the grid at row `y`, from x0 to x1: a hazard the a-priori map lacks."""
    return [(float(x), float(y), r, 0) for x in range(x0, x1 + 1, every)]


def start_vehicle(procs, spec, url: str, *args, name: str = "mavsdk"):
    """The MAVSDK-server vehicle (tests/support/mavsdk_vehicle.py) as its own process, under `procs`."""
    from tests.support.e2e import Proc

    p = Proc(name, [PYTHON, "-m", "tests.support.mavsdk_vehicle", str(spec), "--url", url, *map(str, args)],
             procs.tmp / f"{name}-{len(procs.started)}.out")
    procs.started.append(p)
    return p
