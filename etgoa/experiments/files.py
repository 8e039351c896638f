"""Writing results: JSON (NaN -> null, numpy -> Python) and the per-episode CSV."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np


def plain(x):
    """A JSON-safe copy: numpy scalars and arrays to Python, NaN and inf to None."""
    if isinstance(x, Mapping):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [plain(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return None if math.isnan(x) or math.isinf(x) else x
    return x


def write_json(path: Path, data) -> None:
    path.write_text(json.dumps(plain(data), indent=1, allow_nan=False) + "\n")


def write_csv(path: Path, rows: Iterable[Mapping], columns: list[str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})


def shown_path(p: Path) -> str:
    """`p` as a report shows it: relative to the working directory when inside it, so a report names
    `mission_specs/populations/shipped.toml`, not the checkout or worktree it ran in."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)
