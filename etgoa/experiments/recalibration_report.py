"""The cross-fit report of the reported probability's recalibration on a training calibration run: the current
figures (the raw probabilities) against the out-of-sample recalibrated ones, and the rule of docs/experiments.md
(candidate G) on them."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from etgoa.experiments import population_calibration as pc
from etgoa.experiments import recalibration_fit as rf


def rule_figures(summary: dict) -> dict:
    """The rule's three quantities: pooled sum of |z| over TARGET_K, pooled ECE per k, subgroup cells met."""
    pooled = summary["pooled"]
    zsum = sum(abs(pooled[str(k)]["spiegelhalter_z"]) + abs(pooled[str(k)]["citl_z"]) for k in pc.TARGET_K)
    met = sum(1 for by_k in summary["subgroups"].values() for k in pc.TARGET_K if by_k[str(k)].get("target") is True)
    cells = sum(1 for by_k in summary["subgroups"].values() for k in pc.TARGET_K
                if by_k[str(k)].get("target") is not None)
    return {"zsum": zsum, "ece": {k: pooled[str(k)]["ece"] for k in pc.TARGET_K}, "met": met, "cells": cells}


def verdict(cur: dict, cand: dict) -> dict:
    ok_z = cand["zsum"] < cur["zsum"]
    ok_ece = all(cand["ece"][k] <= cur["ece"][k] + 0.005 for k in pc.TARGET_K)
    ok_met = cand["met"] >= cur["met"]
    return {"zsum": ok_z, "ece": ok_ece, "met": ok_met, "passes": ok_z and ok_ece and ok_met}


def _cell(s: dict) -> str:
    return f"{s['ece']:.3f}, {s['spiegelhalter_z']:+.2f}, {s['citl_z']:+.2f}" if s["n"] else "n/a"


def cross_fit_report(res: dict, w: np.ndarray, source: Path) -> str:
    recs = res["records"]
    names = list(res["weights"])
    at = [int(k) for k in res.get("at", sorted({r["at"] for r in recs}))]
    raw = rf.applied(recs, None)
    crossed, (fit_a, fit_b) = rf.cross_fit(recs, w, res["episodes"])
    cur, cand = pc.summarize(raw, w, at, names), pc.summarize(crossed, w, at, names)
    fc, fg = rule_figures(cur), rule_figures(cand)
    v = verdict(fc, fg)
    lines = [f"# Candidate G (recalibration of the reported probability): cross-fit on {res['population']} training",
             "", f"Records: `{source}` (run seed {res['seed']}, {res['episodes']} episodes per spec, {len(recs)} "
             "records). Half A: episodes below half the count, half B the rest; G's figures are of each half's "
             "records reported with the map fitted on the other half (out of sample), the current figures of the "
             "same records as reported (raw).", "",
             "| pooled (ECE, Spiegelhalter z, CITL z; mean predicted vs delivered) | " +
             " | ".join(f"k = {k}" for k in pc.TARGET_K) + " | sum \\|z\\| | subgroup cells met |",
             "|---|" + "---|" * (len(pc.TARGET_K) + 2)]
    for label, s, f in (("current (raw)", cur, fc), ("G, cross-fitted", cand, fg)):
        row = [f"{_cell(s['pooled'][str(k)])} ({s['pooled'][str(k)]['mean_predicted']:.3f} vs "
               f"{s['pooled'][str(k)]['observed']:.3f})" for k in pc.TARGET_K]
        lines.append(f"| {label} | " + " | ".join(row) + f" | {f['zsum']:.2f} | {f['met']} of {f['cells']} |")
    lines += ["", f"The rule: (1) sum of |z| {fc['zsum']:.2f} -> {fg['zsum']:.2f} ({'holds' if v['zsum'] else 'fails'}); "
              "(2) pooled ECE " + " / ".join(f"{fc['ece'][k]:.4f}" for k in pc.TARGET_K) + " -> " +
              " / ".join(f"{fg['ece'][k]:.4f}" for k in pc.TARGET_K) + f" ({'holds' if v['ece'] else 'fails'}); "
              f"(3) subgroup cells met {fc['met']} -> {fg['met']} ({'holds' if v['met'] else 'fails'}). "
              f"**G {'passes' if v['passes'] else 'fails'}.**", "",
              "| subgroup (current -> G; ECE, Spiegelhalter z, CITL z; n) | " +
              " | ".join(f"k = {k}" for k in pc.TARGET_K) + " |", "|---|" + "---|" * len(pc.TARGET_K)]
    for g in pc.SUBGROUPS:
        row = []
        for k in pc.TARGET_K:
            a, b = cur["subgroups"][g][str(k)], cand["subgroups"][g][str(k)]
            mark = lambda s: "**" if s.get("target") else ""
            row.append(f"{mark(a)}{_cell(a)}{mark(a)} -> {mark(b)}{_cell(b)}{mark(b)} ({b['n']})")
        lines.append(f"| {g} | " + " | ".join(row) + " |")
    lines += ["", "Bold: meets the subgroup target (n >= 200, ECE <= 0.05, both |z| < 3).", "",
              "| per spec (ECE, CITL z: current -> G) | " + " | ".join(f"k = {k}" for k in pc.TARGET_K) + " |",
              "|---|" + "---|" * len(pc.TARGET_K)]
    for n in names:
        row = [f"{cur['per_spec'][n][str(k)]['ece']:.3f}, {cur['per_spec'][n][str(k)]['citl_z']:+.2f} -> "
               f"{cand['per_spec'][n][str(k)]['ece']:.3f}, {cand['per_spec'][n][str(k)]['citl_z']:+.2f}"
               for k in pc.TARGET_K]
        lines.append(f"| {n} | " + " | ".join(row) + " |")
    lines += ["", "The maps (shift, slope; records) fitted on half A / half B, by cell (refuted, unmapped seen, dust "
              "seen, steps from):", "", "| cell | half A | half B |", "|---|---|---|"]
    ia = {(c.refuted, c.unmapped_seen, c.dust_seen, c.step_from): c for c in fit_a.cells}
    ib = {(c.refuted, c.unmapped_seen, c.dust_seen, c.step_from): c for c in fit_b.cells}
    for key in sorted(set(ia) | set(ib)):
        f = lambda c: "-" if c is None else f"{c.shift:+.3f}, {c.slope:.3f}; {c.n}"
        lines.append(f"| {'/'.join('T' if x is True else 'F' if x is False else str(x) for x in key)} | "
                     f"{f(ia.get(key))} | {f(ib.get(key))} |")
    return "\n".join(lines) + "\n"
