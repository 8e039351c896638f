"""`etgoa replay RECORD`: re-run the ET-GOA core over a recorded run and show where its decisions differ.

A record is what `etgoa run --out DIR` leaves: `sitl.tlog` (every frame the vehicle sent and
received: the per-step ETGOA_SENSOR / ETGOA_DETECTIONS, the companion's STATUSTEXT and
missions), `assessments.jsonl` (the companion's log, companion/live/reports.py) and `run.json`
(spec, seed, strategy). RECORD may also be a lone .tlog (then `--spec`, `--seed` say what the
run was), or its `run.mcap` (or any such .mcap file: etgoa/records/), which carries all three:
a run folder is read from its run.mcap when it has one (`--source files` reads the others). The frames become Observations with the companion's own code (frames.hazard, the
PositionEstimator, StepSource.observation), and `companion.core.new_core` decides on them with
the spec's AgentView, so with unchanged settings every decision must come out as recorded.
"""
from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

from etgoa.commands.tlog import TlogError, TlogStats, read_tlog
from etgoa.records import record_files as rf

RUN_JSON = "run.json"
TLOG = "sitl.tlog"
LOG = "assessments.jsonl"
MCAP = "run.mcap"
SOURCES = ("auto", "mcap", "files")
AUTOPILOT, COMPANION = 1, 191
_DETAIL = re.compile(r"^t=(\d+) (\w+):")
_SHORT = re.compile(r"^ETGOA (\S+) conf ")


class RecordError(rf.RecordFileError):
    """A record that cannot be replayed (the message names the file and what is missing)."""


@dataclass
class Record:
    """One recorded run: where it came from and what is in it."""

    spec: str | None = None
    seed: int = 0
    strategy: str | None = None
    sensing: str = "etgoa"  # where the companion's detections came from (etgoa run --sensing)
    navigation: str | None = None  # the run's --navigation over the spec's, if any
    tlog: Path | None = None
    log: Path | None = None
    mcap: Path | None = None
    frames: list = field(default_factory=list)  # (sensor message, [Hazard...]) per step, in step order
    tlog_decisions: list = field(default_factory=list)  # {step, trigger, goal} from the companion's STATUSTEXT
    log_records: list = field(default_factory=list)  # the assessment log's records, as written
    warnings: list = field(default_factory=list)  # what was skipped (a cut last line or frame)

    def decisions(self) -> list[dict]:
        """The recorded decisions: the assessment log's when there is one, else the STATUSTEXT's."""
        if self.log_records:
            return [{"step": r["step"], "trigger": r["trigger"], "goal": r["chosen"]} for r in self.log_records]
        return list(self.tlog_decisions)


def load_record(path: str | Path, spec: str | None = None, seed: int | None = None,
                strategy: str | None = None, need_frames: bool = True, source: str = "auto") -> Record:
    """Read a record (a run folder, a .mcap, a .tlog, or an assessment log .jsonl); raises RecordError."""
    p = Path(path)
    rec = Record()
    if source not in SOURCES:
        raise RecordError(f"record source must be one of {', '.join(SOURCES)}, not {source!r}")
    if p.is_dir() and source != "files" and (p / MCAP).exists():
        p = p / MCAP
    elif p.is_dir() and source == "mcap":
        raise RecordError(f"{p}: no {MCAP} (etgoa run --out {p} writes one)")
    if p.suffix == ".mcap" and p.is_file():
        _read_mcap(rec, p)
    elif p.is_dir():
        meta = p / RUN_JSON
        if meta.exists():
            m = rf.json_object(rf.read_regular(meta, rf.MAX_RUN_JSON), str(meta))
            rec.spec, rec.seed, rec.strategy = rf.run_description(m, str(meta))
            rec.sensing, rec.navigation = rf.run_options(m, str(meta))
        rec.tlog = p / TLOG if (p / TLOG).exists() else None
        rec.log = p / LOG if (p / LOG).exists() else None
        if rec.tlog is None and rec.log is None:
            raise RecordError(f"{p}: no {TLOG} and no {LOG} (etgoa run --out {p} writes both)")
    elif p.suffix == ".jsonl":
        rec.log = p
    elif p.exists():
        rec.tlog = p
    else:
        raise RecordError(f"{p}: no such file or folder")
    rec.warnings += _partial(p.parent / RUN_JSON if p.suffix == ".mcap" else p / RUN_JSON)
    rec.spec = spec or rec.spec
    rec.seed = rec.seed if seed is None else seed
    rec.strategy = strategy or rec.strategy
    if rec.spec is None:
        raise RecordError(f"{p}: which spec ran? no {RUN_JSON} beside it: pass --spec")
    if rec.tlog is not None:
        _read_frames(rec, _tlog_records(rec, rec.tlog))
    if rec.log is not None:
        rec.log_records, cut = read_log(rec.log, with_warnings=True)
        rec.warnings += cut
    if need_frames and not rec.frames:
        raise RecordError(f"{rec.tlog or p}: no ETGOA_SENSOR frames to replay (a SITL tlog is needed: "
                          f"etgoa sitl --tlog FILE, or etgoa run --out DIR)")
    return rec


def _partial(meta: Path) -> list[str]:
    """A warning when etgoa run was stopped by a signal: the record ends before the episode did."""
    if not meta.is_file():
        return []
    try:
        m = rf.json_object(rf.read_regular(meta, rf.MAX_RUN_JSON), str(meta))
    except rf.RecordFileError:
        return []  # a damaged run.json is reported where it is read for the spec
    if not isinstance(m, dict) or m.get("partial") is not True:
        return []
    return [f"{meta.parent}: partial record: etgoa run was stopped by {m.get('stopped_by', 'a signal')} "
            f"after {m.get('after_s', '?')} s, before the episode ended"]


def read_log(path: Path, with_warnings: bool = False):
    """The companion's assessment log: one strict-JSON record per line (a cut last line skipped)."""
    out, warnings = rf.json_lines(path, rf.MAX_LOG_BYTES, _assessment)
    return (out, warnings) if with_warnings else out


def _assessment(r, where: str) -> None:
    if not isinstance(r, dict):
        raise rf.RecordFileError(f"{where}: not an assessment record (a JSON object)")
    rf.whole_number(r.get("step"), "`step`", where, rf.MAX_STEP)
    for k in ("trigger", "chosen"):
        if not isinstance(r.get(k), str):
            raise rf.RecordFileError(f"{where}: not an assessment record (`{k}` must be a name)")


def _read_mcap(rec: Record, path: Path) -> None:
    """The run's description, its frames and the feed's assessments, all from one MCAP file."""
    from etgoa.records.mcap_reader import McapRecordError, read_record, tlog_records

    try:
        contents = read_record(path)
    except McapRecordError as e:
        raise RecordError(str(e)) from None
    rec.mcap = path
    if contents.error:
        rec.warnings.append(f"{path}: cut short or damaged after {len(contents.messages)} messages "
                            f"({contents.error}); the rest used")
    run = contents.metadata.get("run", {})
    rec.spec, rec.seed, rec.strategy = rf.run_description(run, f"{path}: run metadata")
    rec.sensing, rec.navigation = rf.run_options(run, f"{path}: run metadata")
    assessments = {}
    for _vehicle, channel, payload in contents.feed():
        if channel == "assessment" and isinstance(payload, dict) and payload.get("step") is not None:
            try:
                _assessment(payload, f"{path}: assessment {payload.get('seq')!r:.20}")
            except rf.RecordFileError as e:
                raise RecordError(str(e)) from None
            assessments.setdefault(payload.get("seq"), payload)  # one vehicle per run record
    rec.log_records = [assessments[k] for k in sorted(assessments, key=lambda k: (k is None, k or 0))]
    _read_frames(rec, tlog_records(contents))


def _tlog_records(rec: Record, path: Path):
    stats = TlogStats()
    try:
        yield from read_tlog(path, stats)
    except TlogError as e:
        raise RecordError(str(e)) from None
    if stats.cut:
        rec.warnings.append(stats.cut)


def _read_frames(rec: Record, records) -> None:
    """The vehicle's frames by step (the first complete copy of each) and the companion's reports."""
    from companion.live.frames import hazard

    sensors: dict[int, object] = {}
    detections: dict[int, dict[int, list]] = {}
    texts: dict[int, dict[int, str]] = {}  # STATUSTEXT id -> chunk_seq -> text
    last_short = None
    seen_texts = set()
    for r in records:
        m = r.msg
        t, comp = m.get_type(), m.get_srcComponent()
        if comp == AUTOPILOT and t == "ETGOA_SENSOR":
            sensors.setdefault(m.step, m)  # a republished step is the same frame
        elif comp == AUTOPILOT and t == "ETGOA_DETECTIONS":
            detections.setdefault(m.step, {}).setdefault(
                m.first, [hazard(m.kind[i], m.x[i], m.y[i], m.radius[i]) for i in range(min(m.count, 16))])
        elif comp == COMPANION and t == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
            text = text.rstrip("\x00")
            if m.id == 0:  # one-chunk texts: the short report precedes its detail
                short = _SHORT.match(text)
                if short:
                    last_short = short.group(1)
                continue
            key = (m.id, m.chunk_seq, text)
            if key in seen_texts:  # each frame is in the log twice: from the companion, relayed to the GCS
                continue
            seen_texts.add(key)
            chunks = texts.setdefault(m.id, {})
            chunks[m.chunk_seq] = text
            if m.chunk_seq == 0:
                d = _DETAIL.match(text)
                if d:
                    rec.tlog_decisions.append({"step": int(d.group(1)), "trigger": d.group(2),
                                               "goal": last_short})
    from etgoa_msgs.mavlink import etgoa as mav

    over = mav.ETGOA_SENSOR_FLAGS_REACHED | mav.ETGOA_SENSOR_FLAGS_BROKEN | mav.ETGOA_SENSOR_FLAGS_EPISODE_OVER
    for step in sorted(sensors):
        s = sensors[step]
        parts = detections.get(step, {})
        hazards = [h for first in sorted(parts) for h in parts[first]]
        if len(hazards) >= s.n_detections:
            rec.frames.append((s, hazards))
        if s.flags & over:
            break  # the episode's end: what the vehicle sends after it (holding) is not the run


def observations(rec: Record, view):
    """(Observation, sensor flags) per recorded step, built as the companion builds them."""
    import time

    from companion.live.episode_state import Episode
    from companion.live.frames import Frame
    from companion.live.steps import StepSource
    from companion.sensing.dialect import DialectSensing
    from mission_specs.model.geo import GridFrame

    # the companion's own Observation builder (its dialect sensing and position filter), on an
    # episode of which only the position filter is used
    steps = StepSource(view, GridFrame.from_spec(view), DialectSensing(), 1.0, time.monotonic)
    ep = Episode()
    for s, hazards in rec.frames:
        yield steps.observation(Frame(sensor=s, detections={0: hazards}), ep), s.flags


def settings_view(spec, delta=None, rollouts=None, si_method=None, belief=None, predictive=None, trigger=None):
    """The spec's AgentView with the command line's changes to its assessment and belief."""
    from mission_specs.model.agent_view import AgentView

    a = spec.assessment
    changes = {k: v for k, v in (("rollouts", rollouts), ("si_method", si_method), ("predictive", predictive),
                                 ("trigger", trigger)) if v is not None}
    if delta is not None:
        changes["delta"] = {m: float(delta) for m in a.delta}
    spec = replace(spec, assessment=replace(a, **changes))
    if belief is not None:
        spec = replace(spec, belief=replace(spec.belief, kind=belief))
    return AgentView.of(spec)


def replay(rec: Record, view, chart, strategy: str | None = None) -> dict:
    """Drive a fresh core over the record's observations from the a-priori map `chart`; its decisions,
    per assessment."""
    from companion.core import new_core
    from etgoa_msgs.mavlink import etgoa as mav
    from mission_specs.model.policies import spec_policies

    ended = mav.ETGOA_SENSOR_FLAGS_REACHED | mav.ETGOA_SENSOR_FLAGS_BROKEN
    names = list(view.goal_table.names)
    strategy = strategy or view.assessment.strategy
    core = new_core(view, spec_policies(view), strategy, rec.seed)
    out, per_step, final = [], [], None
    for obs, flags in observations(rec, view):
        final = obs
        if not per_step:
            dec = core.reset(obs, chart, trigger="initial" if obs.step == 0 else "resume")
        elif flags & ended:
            break  # the companion decides nothing on the frame that carries the outcome
        else:
            dec = core.update(obs)
        per_step.append({"step": obs.step, "goal": names[dec.goal], "si": dec.si})
        if dec.assessment is not None:
            c = dec.assessment.chosen_assessment
            out.append({"step": dec.step, "trigger": dec.trigger, "goal": names[dec.goal],
                        "confidence": c.confidence,
                        "goals": {g.name: g.confidence for g in dec.assessment.goals}})
        if flags & mav.ETGOA_SENSOR_FLAGS_EPISODE_OVER:
            break
    return {"decisions": out, "steps": per_step, "final": final, "strategy": strategy}


def compare(recorded: list[dict], replayed: list[dict]) -> list[dict]:
    """Steps where the recorded and the replayed assessments differ (a missing one counts)."""
    a = {d["step"]: d for d in recorded}
    b = {d["step"]: d for d in replayed}
    rows = []
    for step in sorted(set(a) | set(b)):
        ra, rb = a.get(step), b.get(step)
        if ra and rb and ra["trigger"] == rb["trigger"] and ra["goal"] == rb["goal"]:
            continue
        rows.append({"step": step, "recorded": None if ra is None else {"trigger": ra["trigger"], "goal": ra["goal"]},
                     "replayed": None if rb is None else {"trigger": rb["trigger"], "goal": rb["goal"]}})
    return rows


def configure(p):
    p.add_argument("record", help="an etgoa run --out folder, its run.mcap, or a SITL .tlog (then --spec)")
    p.add_argument("--spec", help="the mission spec that ran (default: the record's run.json)")
    p.add_argument("--seed", type=int, help="the episode seed (default: the record's, else 0)")
    p.add_argument("--strategy", help="the companion's strategy (default: the record's, else the spec's)")
    p.add_argument("--delta", type=float, help="SI threshold for every monitored marginal (the spec's otherwise)")
    p.add_argument("--rollouts", type=int, help="rollouts per goal and assessment")
    p.add_argument("--si-method", choices=("exact", "gaussian"))
    p.add_argument("--belief", choices=("probabilistic", "certain"))
    p.add_argument("--predictive", choices=("conditioned", "marginal"))
    p.add_argument("--trigger", choices=("evidence", "si"), help="when to re-assess (si: the paper's per-step threshold)")
    p.add_argument("--json", action="store_true", help="one JSON object: settings, recorded, replayed, differences")
    add_source_argument(p)


def add_source_argument(p):
    p.add_argument("--source", choices=SOURCES, default="auto",
                   help=f"for a run folder: its {MCAP} (mcap), its {TLOG} and {LOG} (files), or {MCAP} when there is one (auto)")


def _fmt(d) -> str:
    return "-" if d is None else f"{d['trigger']} -> {d['goal']}"


def open_record(command: str, path, spec=None, seed=None, strategy=None, need_frames: bool = True,
                source: str = "auto"):
    """(record, spec) for `etgoa <command>`, or None after printing one line saying why not."""
    import mission_specs
    from mission_specs import load_spec_or_report

    try:
        rec = load_record(path, spec, seed, strategy, need_frames=need_frames, source=source)
        spec_path = str(mission_specs.resolve(rec.spec))
    except (rf.RecordFileError, OSError) as e:
        print(f"etgoa {command}: {e}", file=sys.stderr)
        return None
    for w in rec.warnings:
        print(f"etgoa {command}: warning: {w}", file=sys.stderr)
    loaded = load_spec_or_report(spec_path)
    if loaded is not None and rec.navigation is not None:  # as the companion of the run applied its --navigation
        loaded = replace(loaded, vehicle=replace(loaded.vehicle, navigation=rec.navigation))
    return None if loaded is None else (rec, loaded)


def main(args) -> int:

    if args.delta is not None and not 0 <= args.delta <= 1:
        print(f"etgoa replay: --delta must be in [0, 1], got {args.delta}", file=sys.stderr)
        return 2
    if args.rollouts is not None and not 1 <= args.rollouts <= 100_000:
        print(f"etgoa replay: --rollouts must be 1..100000, got {args.rollouts}", file=sys.stderr)
        return 2
    loaded = open_record("replay", args.record, args.spec, args.seed, args.strategy, source=args.source)
    if loaded is None:
        return 2
    rec, spec = loaded
    if rec.sensing != "etgoa":  # its observations came from range sweeps, which this replay does not rebuild
        print(f"etgoa replay: {args.record}: the companion ran with --sensing {rec.sensing}; replay rebuilds "
              f"observations from ETGOA frames only", file=sys.stderr)
        return 2
    view = settings_view(spec, args.delta, args.rollouts, args.si_method, args.belief, args.predictive, args.trigger)
    from mission_specs.model.chart import a_priori_map

    result = replay(rec, view, a_priori_map(spec, rec.seed), rec.strategy)
    recorded = rec.decisions()
    diffs = compare(recorded, result["decisions"])
    a = view.assessment
    settings = {"spec": spec.path, "seed": rec.seed, "strategy": result["strategy"], "delta": a.delta,
                "rollouts": a.rollouts, "si_method": a.si_method, "predictive": a.predictive,
                "trigger": a.trigger, "belief": view.belief.kind}
    if rec.mcap is not None:
        source = f"{rec.mcap} (assessment channel)"
    else:
        source = str(rec.log) if rec.log_records else f"{rec.tlog} (STATUSTEXT)"
    if args.json:
        print(json.dumps({"settings": settings, "recorded_from": source, "steps": len(result["steps"]),
                          "recorded": recorded, "replayed": result["decisions"], "differences": diffs}))
        return 0
    print(f"replay of {args.record}: {Path(spec.path).stem}, seed {rec.seed}, {result['strategy']}, delta "
          + ", ".join(f"{m} {d:g}" for m, d in a.delta.items())
          + f", {a.rollouts} rollouts, SI {a.si_method} on the {a.predictive} predictive, trigger {a.trigger}, belief {view.belief.kind}")
    print(f"recorded decisions from {source}")
    if diffs:
        w = max(len(_fmt(d["recorded"])) for d in diffs)
        print(f"{'step':>5}  {'recorded':<{w}}  replayed")
        for d in diffs:
            print(f"{d['step']:>5}  {_fmt(d['recorded']):<{w}}  {_fmt(d['replayed'])}")
    print(f"{len(diffs)} differing decision{'s' if len(diffs) != 1 else ''} over {len(result['steps'])} steps "
          f"({len(recorded)} recorded assessment{'s' if len(recorded) != 1 else ''}, {len(result['decisions'])} replayed)")
    return 0
