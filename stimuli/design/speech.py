"""When the avatar speaks, and how a schedule's conditions fall on speaking and listening time.

A predicted interval that lies where the avatar listens (the other party's turn in a dialogue, or
a pause) shows a resting mouth driven by speech it does not hear, which is a different thing to
notice from a mouth that speaks. A condition whose intervals fall mostly there is confounded with
the speech state, so the schedules balance each condition over the two.

**Speaking time** (:func:`speaking_intervals`) is where the avatar's own voice (the clip's
``voice``: silent in the other party's turns) is active: librosa's ``effects.split`` (frames within
:data:`TOP_DB` of the loudest), gaps shorter than :data:`MIN_PAUSE_S` closed and bursts shorter
than :data:`MIN_SPEECH_S` dropped, then kept inside the avatar's own turns. **Listening time** is
the rest of the clip.

**The balance** (:func:`balance`): in each version, each condition's share of its predicted time
that lies in listening time, against the clip's own share (of the time between the margins). A
schedule meets the study's rule (:func:`check_balance`) when every condition's share lies within
``speech_balance`` of the clip's and, unless ``listening_majority`` is set, below one half: no
condition's intervals lie mostly in listening time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOP_DB = 35.0  # a frame is speech within this many dB of the clip's loudest
MIN_PAUSE_S = 1.0  # shorter silences are part of speaking (between syllables and words), not pauses
MIN_SPEECH_S = 0.10  # shorter bursts are not speech
STATES = ("speaking", "listening")


def speaking_intervals(voice, segments=(), *, top_db: float = TOP_DB) -> list[tuple[float, float]]:
    """The avatar's speaking time (s, module docstring) from its voice (an ``Audio``: samples and
    rate); ``segments``: the clip's (speaker, start, end) turns, whose avatar turns bound it."""
    import librosa

    y = np.asarray(voice.samples, np.float32)
    if not len(y) or float(np.abs(y).max(initial=0.0)) == 0.0:
        return []
    sr = int(voice.sr)
    hop = max(1, sr // 100)  # 10 ms
    spans = librosa.effects.split(y, top_db=top_db, frame_length=4 * hop, hop_length=hop)
    merged: list[list[float]] = []
    for a, b in spans / sr:
        if merged and a - merged[-1][1] < MIN_PAUSE_S:
            merged[-1][1] = float(b)
        else:
            merged.append([float(a), float(b)])
    out = [(a, b) for a, b in merged if b - a >= MIN_SPEECH_S]
    turns = [(a, b) for speaker, a, b in segments if speaker == "avatar"]
    if turns:
        out = [(max(a, ta), min(b, tb)) for a, b in out for ta, tb in turns if min(b, tb) > max(a, ta)]
    return out


def _overlap(intervals, spans) -> float:
    return float(sum(max(0.0, min(b, d) - max(a, c)) for a, b in intervals for c, d in spans))


@dataclass(frozen=True)
class Balance:
    """One version's balance: the clip's listening share and each condition's (fractions)."""

    version: int
    clip_listening: float  # share of the time between the margins that is listening time
    listening: dict[str, float]  # condition -> share of its predicted time in listening time
    predicted_s: dict[str, float]  # condition -> its predicted time (s)


def balance(schedule, conditions, speaking, duration: float, params) -> Balance:
    """The balance of one version's schedule (:class:`stimuli.design.schedule.VersionSchedule`);
    ``conditions``: the condition names by index; ``speaking``: :func:`speaking_intervals`."""
    lo, hi = params.margin_start, duration - params.margin_end
    eligible = max(hi - lo, 1e-9)
    clip_listening = 1.0 - _overlap([(lo, hi)], speaking) / eligible
    per: dict[str, list] = {}
    for k, iv in enumerate(schedule.predicted):
        per.setdefault(conditions[schedule.condition_of(k)], []).append(iv)
    listening, total = {}, {}
    for name, ivs in per.items():
        t = sum(b - a for a, b in ivs)
        total[name] = t
        listening[name] = 1.0 - _overlap(ivs, speaking) / t if t > 0 else 0.0
    return Balance(schedule.version, clip_listening, listening, total)


def problems(b: Balance, params) -> list[str]:
    """Why one version's balance breaks the rule (module docstring); [] when it meets it."""
    out = []
    tol = params.speech_balance
    for name, share in b.listening.items():
        if tol is not None and abs(share - b.clip_listening) > tol + 1e-9:
            out.append(f"version {b.version}: {share:.0%} of {name}'s predicted time is listening time against the "
                       f"clip's {b.clip_listening:.0%} (tolerance {tol:.0%})")
        if not params.listening_majority and share > 0.5 + 1e-9:
            out.append(f"version {b.version}: {name}'s predicted time lies mostly in listening time ({share:.0%})")
    return out


def describe(b: Balance) -> str:
    """One line for the build's log and ``stimuli check``."""
    shares = ", ".join(f"{n} {s:.0%}" for n, s in sorted(b.listening.items()))
    return f"version {b.version}: listening time: clip {b.clip_listening:.0%}; {shares}"


def balance_lines(stimuli) -> list[str]:
    """One line per clip and version of a plan's stimuli (:class:`stimuli.build_plan.Planned`): its
    speech balance, as ``stimuli check`` and the build print it."""
    return [f"{p.clip.where} {p.clip.name}: {describe(p.balance)}" for p in stimuli
            if not p.practice and p.balance is not None]
