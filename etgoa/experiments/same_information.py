"""Could any agent have met the calibration target? Episodes in which the agent received the same.

Specs that share a world generator and mission seed give episode i the same world, and until the
rover meets where the truth departs from the model the agent receives the same view, chart and
observations on both. Pairs (episode i at step k) whose hashes of everything received are equal
(`in_mission.Received`) are pairs no agent can tell apart: any answer f, a function of what was
received, has the same mean on both, so with observed delivery rates o_a and o_b

    max(|mean f - o_a|, |mean f - o_b|) >= |o_a - o_b| / 2

and at least one spec is off by half the gap in the large, whatever the agent. In binomial standard
errors sqrt(o (1 - o) / n), o the pairs' mean rate, a lower bound on how far calibration in the large
is from the truth on one of the two. Equal answers are not equal information (answers are rollout
fractions, often exactly 1): the same-answer count is kept beside it to show how often they differ.
"""
from __future__ import annotations

import math
from typing import Sequence

REFERENCE = "experiment1_static"  # the matched spec the others are paired with


def same_information(records: Sequence[dict], reference: str = REFERENCE) -> list[dict]:
    """One row per (spec, k) with pairs of equal information: their count, the bound, and how many of
    the pairs with equal answers had received different things."""
    ref = {(r["episode"], r["at"]): r for r in records if r["spec"] == reference}
    if not ref:
        return []
    rows = []
    specs = [s for s in dict.fromkeys(r["spec"] for r in records) if s != reference]
    for spec in specs:
        other = {(r["episode"], r["at"]): r for r in records if r["spec"] == spec}
        for k in sorted({key[1] for key in other}):
            keys = [key for key in other if key[1] == k and key in ref]
            same = [(ref[key], other[key]) for key in keys
                    if ref[key].get("received") is not None and ref[key].get("received") == other[key].get("received")]
            answer = [key for key in keys if ref[key]["predicted"] == other[key]["predicted"]]
            answer_not_info = sum(ref[key].get("received") != other[key].get("received") for key in answer)
            row = {"spec": spec, "k": k, "pairs": len(keys), "same_information": len(same),
                   "same_answer": len(answer), "same_answer_other_information": answer_not_info}
            n = len(same)
            if n:
                oa = sum(bool(a["delivered"]) for a, _ in same) / n
                ob = sum(bool(b["delivered"]) for _, b in same) / n
                o = (oa + ob) / 2.0
                se = math.sqrt(max(o * (1.0 - o), 1e-12) / n)
                row.update(predicted=sum(a["predicted"] for a, _ in same) / n, observed_reference=oa, observed=ob,
                           least_bias=abs(oa - ob) / 2.0, least_bias_se=abs(oa - ob) / 2.0 / se)
            rows.append(row)
    return rows


def report_lines(rows: Sequence[dict], reference: str = REFERENCE) -> list[str]:
    if not rows:
        return []
    lines = ["", "## Could any agent have met the target?", "",
             f"Episode i of each spec paired with episode i of `{reference}` (the same world) where the agent had "
             "received exactly the same (view, a-priori map and every observation, by hash): no agent can answer "
             "the two apart, so at least one of the two is off by half the gap in delivered (in the large; in "
             "binomial standard errors in the last column). A large last column: the target cannot be met on both "
             "specs at once by any agent. Beside it, the pairs whose answers were equal, and how many of those had "
             "in fact received different things (equal answers are not equal information).", "",
             "| spec | k | pairs | same information | same answer (of which other information) | answer (mean) | "
             "delivered, reference | delivered, spec | least bias on one of the two | in SE |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = (f"| {r['spec']} | {r['k']} | {r['pairs']} | {r['same_information']} | {r['same_answer']} "
                f"({r['same_answer_other_information']}) |")
        if r["same_information"]:
            lines.append(head + f" {r['predicted']:.3f} | {r['observed_reference']:.3f} | {r['observed']:.3f} | "
                                f"{r['least_bias']:.3f} | {r['least_bias_se']:.1f} |")
        else:
            lines.append(head + " | | | | |")
    return lines
