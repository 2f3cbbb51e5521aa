"""Simulated observers: session logs in the app's format from a model with known parameters, and
the estimates of those parameters from scored data (for recovery checks and power analysis).

The observer model, per phase (``first``, ``repeated``):

- each predicted interval is *noticed* with probability ``hit_prob``; participant i's probability
  is the u_i-quantile of Beta with mean ``hit_prob`` and concentration ``hit_concentration`` (u_i
  uniform, the same in both phases, so the population mean of each phase is exactly its
  ``hit_prob`` and a keen observer is keen in both), shifted per clip by a normal logit offset with
  sd ``item_sd`` (clips differ in how visible their predicted intervals are; 0 keeps means exact);
- a noticed interval is marked from ``start + lag`` for ``hold`` seconds, lag and hold lognormal
  with medians ``lag_median_s``, ``hold_median_s`` and log-sds ``lag_sd_log``, ``hold_sd_log``;
  in the repeated viewing a share ``live_share`` of the stretches is set while the clip plays
  (with the lag, as in the first viewing: both edges "live"), the rest while paused, placed where
  the interval begins (no lag: the participant can scrub to it), within its first frame
  (``PAUSED_FRAME_S``);
- catch intervals are noticed with probability ``catch_hit_prob`` and marked the same way;
- spontaneous marks arrive anywhere in the clip as a Poisson process of rate
  ``false_alarms_per_min`` (times a per-participant gamma factor of mean 1 and shape ``fa_shape``):
  those beginning outside the predicted and catch intervals (extended by the tolerance) are the
  false alarms of :func:`analysis.scoring.viewings.events`; those beginning inside one make it a hit by
  chance, which :func:`analysis.models.estimates.estimate_parameters` corrects for. With ``hit_prob = 0`` predicted and
  captured time are marked alike (the null model of a power analysis);
- overlapping marks merge (a key cannot be pressed twice); a hold running past the clip's end is
  released there, as in the app.

First-viewing marks are logged as ``mark_press`` / ``mark_release`` at the presentation time of the
frame on screen (``floor(t * fps) / fps``, as the app logs ``QVideoFrame.startTime``); repeated-
viewing marks as one ``intervals_final`` record. The session's structure (group, seeded clip order,
practice, breaks, both phases of a clip in turn) follows the app (:mod:`study_app.protocol.session`).
``session_start`` carries ``simulated_observer`` (the model and the seed), so a simulated log can
never pass for a real one.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from analysis.scoring.viewings import RepeatedMarks
from conventions.errors import InputError
from stimuli.bundle.key import Key
from stimuli.bundle.manifest import SessionSettings
from study_app.protocol.log import LogData, SessionLog, make_record
from study_app.protocol.session import clip_order, default_group, session_steps

PAUSED_FRAME_S = 1 / 30  # a stretch set while paused begins within this of its interval's start (s)


@dataclass(frozen=True)
class PhaseModel:
    hit_prob: float = 0.6  # probability of noticing a predicted interval, [0, 1]
    false_alarms_per_min: float = 1.5  # spontaneous marks per minute of captured time
    lag_median_s: float = 0.7  # from the interval's start to the press (s)
    lag_sd_log: float = 0.3
    hold_median_s: float = 0.9  # how long a mark is held (s)
    hold_sd_log: float = 0.4
    catch_hit_prob: float = 0.9
    condition_hit_prob: tuple[tuple[str, float], ...] = ()  # (condition, its hit_prob); others: hit_prob
    live_share: float = 0.0  # repeated viewing: share of stretches set while the clip plays (with the lag), [0, 1]

    def hit_prob_of(self, condition: str) -> float:
        return dict(self.condition_hit_prob).get(condition, self.hit_prob)


@dataclass(frozen=True)
class ObserverModel:
    first: PhaseModel = PhaseModel()
    repeated: PhaseModel = PhaseModel(hit_prob=0.75, false_alarms_per_min=1.0, lag_median_s=0.4, live_share=0.5)
    hit_concentration: float = 20.0  # Beta concentration of participants' hit probabilities
    item_sd: float = 0.0  # logit sd of clip effects on noticing
    fa_shape: float = 8.0  # gamma shape of participants' false-alarm rate factors

    def phase(self, name: str) -> PhaseModel:
        return {"first": self.first, "repeated": self.repeated}[name]

    def as_dict(self) -> dict:
        """The model as JSON holds it (tuples as lists), as the logs record it."""
        import json

        return json.loads(json.dumps(asdict(self)))


@dataclass
class _Clock:
    ns: int = field(default_factory=time.monotonic_ns)

    def advance(self, seconds: float) -> int:
        self.ns += int(seconds * 1e9)
        return self.ns


def _lognormal(rng, median: float, sd_log: float, size=None):
    return median * np.exp(sd_log * rng.standard_normal(size))


def observe(rng, model: ObserverModel, phase: str, entry, p_notice: float | dict[str, float],
            fa_factor: float) -> list[tuple[float, float]]:
    """One observer's marks (s) on one clip in one phase (see the module docstring); ``p_notice``:
    the probability of noticing a predicted interval, or one per condition. In the repeated
    viewing a :class:`analysis.scoring.viewings.RepeatedMarks` whose ``live`` says, per stretch, whether
    its edges were set while the clip played."""
    m = model.phase(phase)
    dur = entry.duration_s
    repeated = phase == "repeated"
    marks = []  # (start, end, live)

    def mark(start: float, hold: float) -> None:
        live = not repeated or bool(rng.random() < m.live_share)
        t = start + float(_lognormal(rng, m.lag_median_s, m.lag_sd_log) if live else rng.uniform(0, PAUSED_FRAME_S))
        marks.append((t, t + hold, live))

    for iv in entry.predicted:
        if rng.random() < (p_notice[iv.condition] if isinstance(p_notice, dict) else p_notice):
            mark(iv.start_s, float(_lognormal(rng, m.hold_median_s, m.hold_sd_log)))
    for iv in entry.catch:
        if rng.random() < m.catch_hit_prob:
            mark(iv.start_s, float(_lognormal(rng, m.hold_median_s, m.hold_sd_log)))
    for t in rng.uniform(0, dur, rng.poisson(m.false_alarms_per_min * fa_factor * dur / 60.0)):
        marks.append((t, t + float(_lognormal(rng, m.hold_median_s, m.hold_sd_log)),
                      not repeated or bool(rng.random() < m.live_share)))
    merged = _merge_flagged([(a, min(b, dur), live) for a, b, live in marks if a < dur])
    if not repeated:
        return [(a, b) for a, b, _ in merged]
    out = RepeatedMarks((a, b) for a, b, _ in merged)
    out.live = [(live, live) for _, _, live in merged]
    return out


def _merge_flagged(marks: list[tuple[float, float, bool]]) -> list[tuple[float, float, bool]]:
    """Overlapping marks merged (a key cannot be pressed twice); a merged stretch is live when
    its first mark was (it is set from its start)."""
    out: list[list] = []
    for a, b, live in sorted(marks):
        if b <= a:
            continue
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b, live])
    return [(a, b, live) for a, b, live in out]


def _groups(key: Key) -> dict[int, list[str]]:
    groups = key.raw.get("groups")
    if not groups:
        raise InputError("the key lists no participant groups (built by an older version?)")
    return {int(g["group"]): list(g["stimuli"]) for g in groups}


@dataclass(frozen=True)
class ObservedSession:
    """What one simulated observer marks in one session, before it is written anywhere."""

    participant: str
    group: int
    order: list[str]
    order_seed: int
    steps: list[tuple[str, bool]]  # (stimulus id, practice) in presentation order
    marks: dict[str, dict[str, list[tuple[float, float]]]]  # stimulus -> phase -> marks (s)


def observe_session(key: Key, participant: str, model: ObserverModel, *, seed: int,
                    phases=SessionSettings.phases, group: int | None = None) -> ObservedSession:
    """The observer's marks on every clip of its group (and the practice), in the app's order."""
    groups = _groups(key)
    group = group or default_group(participant, len(groups))
    order, order_seed = clip_order(groups[group], key.stimulus_set, participant)
    rng = np.random.default_rng([seed, int("".join(c for c in participant if c.isdigit()) or 0)])
    u = float(rng.random())  # the participant's quantile: the same rank among observers in every phase
    base_p = {ph: {c: _beta_quantile(u, model.phase(ph).hit_prob_of(c), model.hit_concentration)
                   for c in key.conditions} for ph in phases}
    fa_factor = float(rng.gamma(model.fa_shape, 1 / model.fa_shape))
    steps = [(e.id, True) for e in key.entries.values() if e.practice] + [(s, False) for s in order]
    marks: dict[str, dict[str, list[tuple[float, float]]]] = {}
    for sid, _ in steps:
        entry = key.entries[sid]
        item_shift = float(rng.normal(0, model.item_sd)) if model.item_sd > 0 else 0.0
        for phase in phases:
            p = {c: _expit(_logit(b) + item_shift) if item_shift else b for c, b in base_p[phase].items()}
            if len(p) == 1:
                p = next(iter(p.values()))
            marks.setdefault(sid, {})[phase] = observe(rng, model, phase, entry, p, fa_factor)
    return ObservedSession(participant, group, order, order_seed, steps, marks)


def simulate_session(key: Key, participant: str, model: ObserverModel, *, seed: int,
                     phases=SessionSettings.phases, break_every: int = SessionSettings.break_every,
                     group: int | None = None) -> list[dict]:
    """Session 1's log records (not yet written; the fields :func:`study_app.protocol.log.make_record` takes)
    of one simulated observer, following the app's session plan (:func:`study_app.protocol.session.session_steps`)."""
    obs = observe_session(key, participant, model, seed=seed, phases=phases, group=group)
    practice = next((sid for sid, is_practice in obs.steps if is_practice), None)
    steps, _ = session_steps(obs.order, tuple(phases), break_every, practice=practice)
    clock = _Clock()
    records: list[dict] = []

    def rec(event, entry=None, phase=None, media_us=None, at_ns=None, **data):
        records.append({"event": event, "clip": entry.id if entry else None,
                        "clip_sha256": entry.sha256 if entry else None, "phase": phase, "media_time_us": media_us,
                        "monotonic_ns": clock.ns if at_ns is None else at_ns, "data": data})

    rec("session_start", group=obs.group, order=obs.order, order_seed=obs.order_seed, phases=list(phases),
        resumes=[], completed=[], simulated_observer={"model": model.as_dict(), "seed": seed})
    for step in steps:
        if step.kind == "consent":
            rec("consent", accepted=True)
            clock.advance(20)
        elif step.kind == "instructions":
            rec("instructions")
        elif step.kind == "break":
            rec("break_start")
            clock.advance(30)
            rec("break_end")
        elif step.kind == "first":
            _first_viewing(rec, clock, key.entries[step.clip], obs.marks[step.clip]["first"])
        elif step.kind == "repeated":
            entry, marks = key.entries[step.clip], obs.marks[step.clip]["repeated"]
            clock.advance(1)
            rec("clip_start", entry, "repeated", 0)
            clock.advance(entry.duration_s * 2)  # replaying and editing takes longer
            rec("intervals_final", entry, "repeated", None,
                intervals_us=[[int(round(a_ * 1e6)), int(round(b_ * 1e6))] for a_, b_ in marks],
                edges_live=[[bool(x), bool(y)] for x, y in getattr(marks, "live", [(True, True)] * len(marks))])
    rec("session_end", reason="completed")
    return records


def _first_viewing(rec, clock: _Clock, entry, marks) -> None:
    """A first viewing's records: press and release at the frames on screen, the clip's end."""
    clock.advance(1)
    rec("clip_start", entry, "first", 0)
    t0, dur_us = clock.ns, int(round(entry.duration_s * 1e6))
    for a_, b_ in marks:
        rec("mark_press", entry, "first", _frame_us(a_, entry.fps), at_ns=t0 + int(a_ * 1e9))
        if b_ >= entry.duration_s:
            rec("mark_release", entry, "first", dur_us, at_ns=t0 + dur_us * 1000, closed_at_clip_end=True)
        else:
            rec("mark_release", entry, "first", _frame_us(b_, entry.fps), at_ns=t0 + int(b_ * 1e9))
    clock.advance(entry.duration_s)
    rec("clip_end", entry, "first", dur_us)


def write_plans(key: Key, folder, codes, model: ObserverModel = ObserverModel(), *, seed: int = 0,
                phases=SessionSettings.phases, judges=None) -> list[Path]:
    """Input plans (``study_app.desktop.simulated``'s format) with these observers' marks, ``FOLDER/<code>.json``,
    for simulated participants in the real app (``python -m study_app BUNDLE --simulate CODE --plans``);
    ``judges``: an :class:`analysis.simulation.judges.Observers` answering the key's judged tests
    (their answers in the plans; default: qualities captured 1, every condition 0)."""
    from analysis.simulation.judges import Observers, plan_answers
    from study_app.protocol.input_plan import write_input_plan

    judges = judges or Observers({"captured": 1.0})
    paths = []
    for code in codes:
        obs = observe_session(key, code, model, seed=seed, phases=phases)
        source = {"simulated_observer": {"model": model.as_dict(), "seed": seed}, "stimulus_set": key.stimulus_set}
        live = {sid: [bool(x) for x, _ in getattr(phases_.get("repeated"), "live", [])]
                for sid, phases_ in obs.marks.items() if "repeated" in phases_}
        answers = plan_answers(key, code, judges, seed) if key.tests else None
        if answers:
            source["judges"] = {"quality": judges.quality, "seed": seed}
        paths.append(write_input_plan(Path(folder) / f"{code}.json", code, obs.marks, source, live=live,
                                      answers=answers))
    return paths


def _frame_us(t: float, fps: float) -> int:
    """Presentation time (us) of the frame on screen at media time t (s)."""
    return int(round(math.floor(t * fps + 1e-9) / fps * 1e6))


def _beta_quantile(u: float, mean: float, concentration: float) -> float:
    """The u-quantile of Beta with this mean and concentration (the mean itself when degenerate)."""
    from scipy.stats import beta

    if not 0 < mean < 1 or not math.isfinite(concentration):
        return mean
    return float(beta.ppf(u, mean * concentration, (1 - mean) * concentration))


def _logit(p: float) -> float:
    p = min(max(p, 1e-9), 1 - 1e-9)
    return math.log(p / (1 - p))


def _expit(x: float) -> float:
    return 1 / (1 + math.exp(-x))


def participant_codes(n: int, start: int = 1, prefix: str = "S") -> list[str]:
    """S001, S002, ... (simulated observers' codes; the app's pattern: letters then digits)."""
    return [f"{prefix}{k:03d}" for k in range(start, start + n)]


def simulate(key: Key, n_participants: int, model: ObserverModel = ObserverModel(), *, seed: int = 0,
             codes=None, **kw) -> list[LogData]:
    """Simulated sessions in memory (as :func:`study_app.protocol.log.read_log` returns them)."""
    codes = list(codes) if codes is not None else participant_codes(n_participants)
    out = []
    for pid in codes:
        records = simulate_session(key, pid, model, seed=seed, **kw)
        full = [make_record(k, r["event"], participant=pid, session=1, stimulus_set=key.stimulus_set,
                            app_version="simulated", clip=r["clip"], clip_sha256=r["clip_sha256"], phase=r["phase"],
                            media_time_us=r["media_time_us"], monotonic_ns=r["monotonic_ns"], wall_time=None,
                            data=r["data"]) for k, r in enumerate(records)]
        out.append(LogData(Path(f"<simulated {pid}>"), tuple(full), False))
    return out


def write_logs(key: Key, folder, n_participants: int, model: ObserverModel = ObserverModel(), *, seed: int = 0,
               codes=None, progress: bool = False, **kw) -> list[Path]:
    """Write simulated sessions as session-log files (``study_app.protocol.log``) under ``folder``."""
    from tqdm import tqdm

    codes = list(codes) if codes is not None else participant_codes(n_participants)
    taken = [pid for pid in codes if any((Path(folder) / pid).glob(f"{pid}-s01-*.jsonl"))]
    if taken:
        raise FileExistsError(f"{folder} already holds session logs of {', '.join(taken)}; choose another folder "
                              "or other participant numbers (nothing was written)")
    paths = []
    for pid in tqdm(codes, desc="simulated sessions", unit="session", disable=not progress):
        records = simulate_session(key, pid, model, seed=seed, **kw)
        with SessionLog.create(folder, pid, 1, key.stimulus_set, durable=False) as log:
            for r in records:
                log.write(r["event"], clip=r["clip"], clip_sha256=r["clip_sha256"], phase=r["phase"],
                          media_time_us=r["media_time_us"], monotonic_ns=r["monotonic_ns"], **r["data"])
            paths.append(log.path)
    return paths
