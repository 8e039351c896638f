"""Helpers shared by the tests: paths, spec builders, process harnesses, zenoh and MAVLink clients."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "mission_specs"
DEMO = SPECS / "demo.toml"
STATIC = SPECS / "experiment1_static.toml"
DYNAMIC = SPECS / "experiment1_dynamic.toml"
BAD_SPECS = ROOT / "tests" / "specs" / "bad"
# the interpreter the suite runs in (scripts/test activates .venv), for child processes
PYTHON = sys.executable
