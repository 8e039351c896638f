"""`etgoa validate`: every malformed spec under tests/specs/bad gives its exact problem lines and exit 2.

Each bad spec says on its first line what is wrong with it and lists, at its end, the
problems the validator must report, one `# expect: LINE: field.path: message` comment each
(LINE is `-` where no line can be known). The command runs for real, as a subprocess.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import ROOT

BAD = sorted((ROOT / "tests" / "specs" / "bad").glob("*.toml"))
SHIPPED = sorted((ROOT / "mission_specs").glob("*.toml"))
EXPECT = re.compile(r"^# expect: (-|\d+): (\S+): (.+)$")


def validate(*files: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "etgoa.cli", "validate", *map(str, files)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)


def expected_lines(spec: Path) -> list[str]:
    rel = spec.relative_to(ROOT).as_posix()
    out = []
    for line in spec.read_bytes().decode("utf-8", "replace").splitlines():
        m = EXPECT.match(line)
        if m:
            where = rel if m.group(1) == "-" else f"{rel}:{m.group(1)}"
            out.append(f"{where}: {m.group(2)}: {m.group(3)}")
    return out


def test_there_are_enough_bad_specs():
    assert len(BAD) >= 15


@pytest.mark.parametrize("spec", BAD, ids=[p.stem for p in BAD])
def test_bad_spec_gives_its_problem_lines(spec):
    first = spec.read_bytes().split(b"\n", 1)[0]
    assert first.startswith(b"# ") and len(first) > 20, "first line must say what is wrong"
    want = expected_lines(spec)
    assert want, f"{spec.name} lists no '# expect:' lines"
    res = validate(spec.relative_to(ROOT))
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stdout == ""
    got = res.stderr.splitlines()
    assert got == want
    for line in got:  # the form every consumer relies on: FILE[:LINE]: field.path: what
        assert re.match(r"^tests/specs/bad/[\w.]+\.toml(:\d+)?: \S+: \S", line), line


@pytest.mark.parametrize("spec", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_spec_is_valid(spec):
    res = validate(spec)
    assert res.returncode == 0, res.stderr
    assert res.stdout == f"OK {spec}\n"
    assert res.stderr == ""


def test_several_files_report_each_and_fail_if_any_is_bad():
    good, bad = "mission_specs/demo.toml", ROOT / "tests/specs/bad/wrong_types.toml"
    res = validate(good, bad.relative_to(ROOT), good)
    assert res.returncode == 2
    assert res.stdout == f"OK {good}\nOK {good}\n"
    assert res.stderr.splitlines() == expected_lines(bad)


@pytest.mark.parametrize("case", ["missing", "directory", "empty", "binary"])
def test_unreadable_inputs_give_one_line_and_exit_2(case, tmp_path):
    if case == "missing":
        target, what = tmp_path / "nope.toml", "no such file"
    elif case == "directory":
        target, what = tmp_path, "is a directory"
    elif case == "empty":  # valid TOML, but no world and no goals
        target = tmp_path / "empty.toml"
        target.write_text("")
        what = "missing required table"
    else:  # valid UTF-8 but a NUL byte: TOML rejects it, with its line
        target = tmp_path / "nul.toml"
        target.write_bytes(b"[world]\nsize = [5, 5]\x00\n")
        what = "invalid TOML"
    res = validate(target)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert res.stderr.strip() and all(ln.startswith(str(target)) for ln in res.stderr.splitlines())
    assert what in res.stderr
    if case == "binary":
        assert res.stderr.startswith(f"{target}:2: <syntax>: ")


def test_no_arguments_is_a_usage_error():
    res = validate()
    assert res.returncode == 2
    assert "usage" in res.stderr and "Traceback" not in res.stderr
