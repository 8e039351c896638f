"""Human-readable confidence reports, shared by STATUSTEXT, the live views and logs.

`short_report` is the 50-character line the vehicle relays to ground stations, e.g.
`ETGOA A2 conf 0.83 likely si 0.02`; `detail_report` is the longer text that goes out in
chunks.
"""
from __future__ import annotations

from companion.core import AssessmentRecord

STATUSTEXT_LEN = 50


def short_report(rec: AssessmentRecord, names) -> str:
    g = rec.chosen_assessment
    si = [v for v in rec.si.values() if v is not None]
    si_txt = f" si {min(si):.2f}" if si else ""
    text = f"ETGOA {names[rec.chosen]} conf {g.confidence:.2f} {g.label}{si_txt}"
    return text[:STATUSTEXT_LEN]


def detail_report(rec: AssessmentRecord) -> str:
    parts = [f"t={rec.step} {rec.trigger}:"]
    for g in rec.goals:
        parts.append(f"{g.name} p={g.success_probability:.2f} {g.label}")
    parts.append(f"{rec.rollouts} rollouts {rec.compute_ms:.0f} ms")
    return " ".join(parts)
