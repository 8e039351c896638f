"""The shipped mission specs, installed as package data and found by name (`etgoa run demo`)."""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def shipped() -> dict[str, Path]:
    """Name -> path of every shipped spec."""
    root = resources.files(__name__)
    return {p.name[:-5]: Path(str(p)) for p in root.iterdir() if p.name.endswith(".toml")}


def resolve(name_or_path: str | Path) -> Path:
    """A path as given if it exists (or looks like a path), else the shipped spec of that name."""
    p = Path(name_or_path)
    if p.exists() or p.suffix or len(p.parts) > 1:
        return p
    return shipped().get(str(name_or_path), p)
