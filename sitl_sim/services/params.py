"""The parameter protocol: a typed, range-checked table and the PARAM_VALUE messages it answers with.

Values travel as ArduPilot sends them: the float field holds the number itself (integers
are cast, not bit-copied), param_type says INT32 or REAL32. Every PARAM_SET of a known
name is answered with PARAM_VALUE carrying the value now in force: the new one, or the
unchanged one when the set was refused (read-only, out of range, not a number), which is
how ArduPilot tells a GCS "no". Unknown names get no answer (no PARAM_ERROR in this
dialect), as ArduPilot does. The table knows nothing about what the values do; the vehicle
registers a callback. `ParamService` answers the PARAM_* messages over one table and, like
the mission protocol, returns what to send rather than sending it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from etgoa_msgs.mavlink import etgoa as dialect

INT, REAL = dialect.MAV_PARAM_TYPE_INT32, dialect.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamDef:
    name: str  # at most 16 characters (PARAM_VALUE.param_id)
    default: float
    kind: int = REAL  # INT or REAL
    lo: float = -math.inf
    hi: float = math.inf
    readonly: bool = False
    doc: str = ""


class ParamTable:
    def __init__(self, defs: list[ParamDef], on_change: Callable[[str, float], None] | None = None):
        for d in defs:
            assert len(d.name) <= 16, d.name
        self.defs = {d.name: d for d in defs}
        self.order = [d.name for d in defs]
        self.values = {d.name: self._coerce(d, d.default) for d in defs}
        self.on_change = on_change

    @staticmethod
    def _coerce(d: ParamDef, v: float) -> float:
        return float(int(round(v))) if d.kind == INT else float(v)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def get_int(self, name: str) -> int:
        return int(self.values[name])

    def set(self, name: str, value: float, *, force: bool = False) -> tuple[bool, str]:
        """Try to set; (accepted, reason). `force` lets the vehicle update read-only mirrors."""
        d = self.defs.get(name)
        if d is None:
            return False, "unknown parameter"
        if d.readonly and not force:
            return False, "read-only"
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return False, "not a finite number"
        if not d.lo <= value <= d.hi:
            return False, f"out of range {d.lo:g}..{d.hi:g}"
        v = self._coerce(d, value)
        changed = v != self.values[name]
        self.values[name] = v
        if changed and self.on_change and not force:
            self.on_change(name, v)
        return True, ""

    def value_msg(self, name: str):
        d = self.defs[name]
        return dialect.MAVLink_param_value_message(
            name.encode("ascii"), float(self.values[name]), d.kind, len(self.order), self.order.index(name))

    def lookup(self, param_id, index: int) -> str | None:
        """PARAM_REQUEST_READ addressing: by index when index >= 0, else by name."""
        if index is not None and 0 <= index < len(self.order):
            return self.order[index]
        name = param_id.decode("ascii", "replace") if isinstance(param_id, bytes) else str(param_id)
        name = name.rstrip("\x00")
        return name if name in self.defs else None


def decode_name(param_id) -> str:
    name = param_id.decode("ascii", "replace") if isinstance(param_id, bytes) else str(param_id)
    return name.rstrip("\x00")


class ParamService:
    """PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET over one ParamTable.

    handle(msg, peer) returns (msg, to) pairs, to = None for every link; on_refused(name, why)
    is called before a refused set is answered, so the vehicle can say why in a STATUSTEXT.
    """

    MESSAGES = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")

    def __init__(self, table: ParamTable, on_refused: Callable[[str, str], None]):
        self.table = table
        self.on_refused = on_refused

    def handle(self, m, peer) -> list:
        t = self.table
        kind = m.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [(t.value_msg(name), peer) for name in t.order]
        if kind == "PARAM_REQUEST_READ":
            name = t.lookup(m.param_id, m.param_index)
            return [] if name is None else [(t.value_msg(name), peer)]
        name = decode_name(m.param_id)
        if name not in t.defs:
            return []  # unknown: no answer, as ArduPilot
        ok, why = t.set(name, m.param_value)
        if ok:
            return [(t.value_msg(name), None)]  # everyone learns the new value
        self.on_refused(name, why)
        return [(t.value_msg(name), peer)]  # the value in force: "no"
