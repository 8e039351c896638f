"""The spec reader's core: typed getters that collect every problem with its field path and line.

`Reader.get` reads one declared field (mission_specs.schema) with the default, bounds and
choices its declaration carries; the other getters serve fields with readers of their own.
"""
from __future__ import annotations

import difflib
import json
import math
from typing import Any

from mission_specs.positions import join, key_lines, parent
from mission_specs.schema import Num, Text, decl, key_of

UNSET = object()


def as_toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(as_toml(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {as_toml(e)}" for k, e in v.items()) + " }"
    return str(v)


def show(v: Any) -> str:
    """A value as it would be written in TOML, cut short for long lists and tables."""
    s = as_toml(v)
    return s if len(s) <= 60 else s[:57] + "..."


def finite(v: Any) -> bool:
    """A finite number; an int always is (math.isfinite would overflow converting a huge one)."""
    return isinstance(v, int) or math.isfinite(v)


def is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class Reader:
    """Walks the parsed TOML, converting fields and collecting problems with their paths."""

    def __init__(self, path: str, text: str):
        self.path = path
        self.lines = key_lines(text)
        self.problems: list[str] = []
        self._order: list[int] = []

    def line_of(self, fpath: str) -> int | None:
        """The field's own line, else the line of the nearest enclosing table that exists."""
        p = fpath
        while p:
            if p in self.lines:
                return self.lines[p]
            p = parent(p)
        return None

    def problem(self, fpath: str, what: str) -> None:
        line = self.line_of(fpath) if fpath else None
        where = f"{self.path}:{line}" if line else self.path
        self.problems.append(f"{where}: {fpath or '<top>'}: {what}")
        self._order.append(line or 0)

    def sorted_problems(self) -> list[str]:
        """In file order (problems without a line first); problems of one line in reading order."""
        return [p for _, _, p in sorted(zip(self._order, range(len(self.problems)), self.problems))]

    # -- typed getters; each returns the default (or None) after recording a problem
    def get(self, d: dict, cls, name: str, prefix: str, default: Any = UNSET, **bounds):
        """The declared field `name` of schema class `cls` from table `d` at `prefix`.

        `default` and `bounds` (lo, hi) override the declaration where an earlier field
        decides them (delivery_budget defaults to steps; a crater_hits threshold < breaking_hits).
        """
        f = decl(cls, name)
        check, key = f.metadata["check"], key_of(f)
        fpath = join(prefix, key)
        default = f.default if default is UNSET else default
        required = f.metadata["required"]
        if isinstance(check, Num):
            v = self.number(d, key, fpath, default, integer=check.integer, lo=bounds.get("lo", check.lo),
                            hi=bounds.get("hi", check.hi), lo_open=check.lo_open, required=required)
            return float(v) if v is not None and not check.integer else v
        if isinstance(check, Text):
            return self.string(d, key, fpath, default, choices=check.choices, required=required)
        raise TypeError(f"{cls.__name__}.{name} has a reader of its own")

    def table(self, d: dict, key: str, fpath: str, required: bool = False) -> dict:
        if key not in d:
            if required:
                self.problem(fpath, "missing required table")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            self.problem(fpath, f"must be a table, got {show(v)}")
            return {}
        return v

    def unknown(self, d: dict, allowed, prefix: str) -> None:
        for k in d:
            if k not in allowed:
                close = difflib.get_close_matches(k, sorted(allowed), n=1, cutoff=0.6)
                hint = f"did you mean {show(close[0])}?" if close else f"allowed: {', '.join(sorted(allowed))}"
                self.problem(join(prefix, k), f"unknown field ({hint})")

    def number(self, d: dict, key: str, fpath: str, default=None, *, integer=False, lo=None, hi=None,
               lo_open=False, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        if not is_num(v) or (integer and not isinstance(v, int)):
            self.problem(fpath, f"must be {'an integer' if integer else 'a number'}, got {show(v)}")
            return default
        if isinstance(v, float) and not math.isfinite(v):
            self.problem(fpath, f"must be finite, got {show(v)}")
            return default
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.problem(fpath, f"must be {'>' if lo_open else '>='} {lo}, got {show(v)}")
            return default
        if hi is not None and v > hi:
            self.problem(fpath, f"must be <= {hi}, got {show(v)}")
            return default
        return v

    def string(self, d: dict, key: str, fpath: str, default=None, *, choices=None, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        if not isinstance(v, str):
            self.problem(fpath, f"must be a string, got {show(v)}")
            return default
        if choices and v not in choices:
            close = difflib.get_close_matches(v, choices, n=1, cutoff=0.6)
            hint = f" (did you mean {show(close[0])}?)" if close else ""
            self.problem(fpath, f"must be one of {', '.join(c for c in choices if c)}, got {show(v)}{hint}")
            return default
        return v

    def pair(self, d: dict, key: str, fpath: str, default=None, *, integer=False, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        ok = isinstance(v, list) and len(v) == 2 and all(
            is_num(e) and (not integer or isinstance(e, int)) and finite(e) for e in v)
        if not ok:
            self.problem(fpath, f"must be a pair of {'integers' if integer else 'numbers'} [a, b], got {show(v)}")
            return default
        return (v[0], v[1])

    def names(self, d: dict, key: str, fpath: str, default=(), *, choices=None, noun=None, nonempty=False):
        """A list of distinct strings, each checked on its own path `fpath[i]`; None if any is wrong."""
        if key not in d:
            return list(default)
        v = d[key]
        if not isinstance(v, list):
            self.problem(fpath, f"must be a list of strings, got {show(v)}")
            return None
        if nonempty and not v:
            self.problem(fpath, "must not be empty")
            return None
        out: list[str] = []
        ok = True
        for i, s in enumerate(v):
            ep = f"{fpath}[{i}]"
            if not isinstance(s, str):
                self.problem(ep, f"must be a string, got {show(s)}")
                ok = False
            elif choices is not None and s not in choices:
                if noun:
                    self.problem(ep, f"unknown {noun} {show(s)} ({noun}s: {', '.join(choices) or 'none'})")
                else:
                    self.problem(ep, f"must be one of {', '.join(choices)}, got {show(s)}")
                ok = False
            elif s in out:
                self.problem(ep, f"{show(s)} is listed twice")
                ok = False
            else:
                out.append(s)
        return out if ok else None


