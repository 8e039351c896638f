"""Could any agent have met the calibration target? Episodes the agent could not tell apart.

Specs that share a world generator and mission seed give episode i the same world, and until the
rover sees where the truth departs from the model (a step in dust when only the dust slip
differs; a view of the changed map) the agent's state, and so its answer, is the same on both.
Among such pairs (episode i at step k, the same answer on both specs to the last bit), any
answer f, being a function of the same information, has the same mean on both; with observed
delivery rates o_a and o_b,

    max(|mean f - o_a|, |mean f - o_b|) >= |o_a - o_b| / 2

so at least one spec is off by half the gap in the large, whatever the agent. In binomial
standard errors sqrt(o (1 - o) / n), o the pairs' mean rate, that is a lower bound on how far
calibration in the large can be from the truth on one of the two.
"""
from __future__ import annotations

import math
from typing import Sequence

REFERENCE = "experiment1_static"  # the matched spec the others are paired with


def same_answer(records: Sequence[dict], reference: str = REFERENCE) -> list[dict]:
    """One row per (spec, k): the pairs with the reference whose answers are equal, and the bound."""
    ref = {(r["episode"], r["at"]): r for r in records if r["spec"] == reference}
    if not ref:
        return []
    rows = []
    specs = [s for s in dict.fromkeys(r["spec"] for r in records) if s != reference]
    for spec in specs:
        other = {(r["episode"], r["at"]): r for r in records if r["spec"] == spec}
        for k in sorted({key[1] for key in other}):
            keys = [key for key in other if key[1] == k and key in ref]
            pairs = [(ref[key], other[key]) for key in keys if ref[key]["predicted"] == other[key]["predicted"]]
            n = len(pairs)
            if not n:
                continue
            p = sum(a["predicted"] for a, _ in pairs) / n
            oa = sum(bool(a["delivered"]) for a, _ in pairs) / n
            ob = sum(bool(b["delivered"]) for _, b in pairs) / n
            o = (oa + ob) / 2.0
            se = math.sqrt(max(o * (1.0 - o), 1e-12) / n)
            rows.append({"spec": spec, "k": k, "pairs": len(keys), "same_answer": n, "predicted": p,
                         "observed_reference": oa, "observed": ob, "least_bias": abs(oa - ob) / 2.0,
                         "least_bias_se": abs(oa - ob) / 2.0 / se})
    return rows


def report_lines(rows: Sequence[dict], reference: str = REFERENCE) -> list[str]:
    if not rows:
        return []
    lines = ["", "## Could any agent have met the target?", "",
             f"Episode i of each spec paired with episode i of `{reference}` (the same world), where the agent "
             "gave the same answer to the last bit on both: it had the same information, so any agent would have "
             "answered both alike, and at least one of the two is off by half the gap in delivered (in the "
             "large; in binomial standard errors in the last column). A pair set with a large last column "
             "means the target cannot be met on both specs at once.", "",
             "| spec | k | pairs | same answer | answer (mean) | delivered, reference | delivered, spec | "
             "least bias on one of the two | in SE |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['spec']} | {r['k']} | {r['pairs']} | {r['same_answer']} | {r['predicted']:.3f} | "
                     f"{r['observed_reference']:.3f} | {r['observed']:.3f} | {r['least_bias']:.3f} | "
                     f"{r['least_bias_se']:.1f} |")
    return lines
