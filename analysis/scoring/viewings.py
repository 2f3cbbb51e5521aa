"""Scoring one participant's marks on one clip version: the paper's eqs. 7 and 8, exactly.

    U = the participant's unnatural intervals, shifted earlier by the reaction lag, within the clip
    P = predicted intervals minus the excluded zones (transitions and catch intervals by default)
    C = the rest of the clip minus the excluded zones
    detection rate = |P ∩ U| / |P|        (eq. 7)
    ambiguity      = |C ∩ U| / |C|        (eq. 8)

Marks come from session logs (:mod:`study_app.protocol.log`): in the first viewing a ``mark_press`` /
``mark_release`` pair is one interval (media times in microseconds); in the repeated viewing the
``intervals_final`` record lists them. A press never released (the session was killed) gives no
interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from analysis.scoring.intervals import (
    Interval,
    intersect,
    intersect_normal,
    length,
    length_normal,
    normalize,
    shift,
    subtract,
)


@dataclass(frozen=True)
class Rates:
    detection: float  # |P ∩ U| / |P|, NaN when P is empty
    ambiguity: float  # |C ∩ U| / |C|, NaN when C is empty
    predicted_s: float  # |P|
    captured_s: float  # |C|
    marked_s: float  # |U| within the clip
    predicted_marked_s: float = 0.0  # |P ∩ U|
    captured_marked_s: float = 0.0  # |C ∩ U|


def rates(marked: list[Interval], predicted: list[Interval], duration: float, *, lag: float = 0.0,
          exclude: list[Interval] = ()) -> Rates:
    """Detection rate and ambiguity for one clip version (seconds; ``lag`` >= 0 shifts marks earlier)."""
    return RateSets.of(predicted, duration, exclude).rates(marked_within(marked, duration, lag))


def marked_within(marked: list[Interval], duration: float, lag: float = 0.0) -> list[Interval]:
    """U: the marks moved ``lag`` seconds earlier, within the clip [0, duration)."""
    return shift(marked, -lag, 0.0, duration)


@dataclass(frozen=True)
class RateSets:
    """What eqs. 7-8 need of one clip version apart from the marks (prepared once per version,
    then :meth:`rates` per participant): P and C as normal sets (seconds) and their lengths."""

    p: list[Interval]
    c: list[Interval]
    lp: float
    lc: float

    @classmethod
    def of(cls, predicted: list[Interval], duration: float, exclude: list[Interval] = ()) -> RateSets:
        p = subtract(intersect(predicted, [(0.0, duration)]), exclude)
        c = subtract(subtract([(0.0, duration)], predicted), exclude)
        return cls(p, c, length(p), length(c))

    def rates(self, u: list[Interval]) -> Rates:
        """Rates of U (:func:`marked_within`: lag-shifted, within the clip, a normal set)."""
        lp, lc = self.lp, self.lc
        pu, cu = length_normal(intersect_normal(self.p, u)), length_normal(intersect_normal(self.c, u))
        return Rates(pu / lp if lp > 0 else math.nan, cu / lc if lc > 0 else math.nan, lp, lc, length_normal(u), pu,
                     cu)


def first_viewing_marks(records, clip: str) -> list[Interval]:
    """Press-release pairs of the first viewing of ``clip`` as intervals in seconds."""
    out, start = [], None
    for r in records:
        if r.get("clip") != clip or r.get("phase") != "first":
            continue
        if r["event"] == "mark_press" and start is None:
            start = r["media_time_us"] / 1e6
        elif r["event"] == "mark_release" and start is not None:
            out.append((start, r["media_time_us"] / 1e6))
            start = None
    return normalize(out)


class RepeatedMarks(list):
    """The confirmed intervals of a repeated viewing (a list of (start, end) seconds) with
    ``live``: per interval, whether each edge was set while the clip played (all True for logs
    that do not record it, so that a lag moves every edge, as it did before)."""

    live: list[tuple[bool, bool]]


def repeated_viewing_marks(records, clip: str) -> RepeatedMarks | None:
    """The confirmed intervals of the repeated viewing of ``clip`` (the last confirmation), or None."""
    final = [r for r in records if r["event"] == "intervals_final" and r.get("clip") == clip]
    if not final:
        return None
    data = final[-1]["data"]
    ivs = [(a / 1e6, b / 1e6) for a, b in data["intervals_us"]]
    flags = data.get("edges_live")
    if not isinstance(flags, list) or len(flags) != len(ivs):
        flags = [(True, True)] * len(ivs)
    pairs = sorted(zip(ivs, flags, strict=True))
    out = RepeatedMarks(normalize(ivs))
    # normalize() merges touching intervals; a merged interval keeps its outer edges' flags
    out.live = []
    for a, b in out:
        inside = [(iv, f) for iv, f in pairs if a <= iv[0] and iv[1] <= b]
        first = min(inside, key=lambda x: x[0][0]) if inside else ((a, b), (True, True))
        last = max(inside, key=lambda x: x[0][1]) if inside else ((a, b), (True, True))
        out.live.append((bool(first[1][0]), bool(last[1][1])))
    return out


def lagged(marks, phase: str, lag: float, lag_repeated: float | None = None) -> tuple[list[Interval], float]:
    """(marks, lag) to score: a first viewing's marks with ``lag`` (every edge moves: each is a
    reaction); a repeated viewing's with only the edges set while the clip played moved earlier by
    ``lag_repeated`` (default ``lag``), the others as placed, and lag 0."""
    if phase != "repeated" or not isinstance(marks, RepeatedMarks):
        return marks, lag
    shift = lag if lag_repeated is None else lag_repeated
    moved = [(max(a - shift * la, 0.0), max(b - shift * lb, 0.0)) for (a, b), (la, lb) in zip(marks, marks.live,
                                                                                            strict=True)]
    return normalize((a, b) for a, b in moved if b > a), 0.0


@dataclass(frozen=True)
class Events:
    hits: int  # predicted intervals marked within the tolerance
    predicted: int  # predicted intervals
    false_alarms: int  # marks beginning in no predicted or catch interval (with the tolerance)
    exposure_min: float  # minutes in which a mark counts as a false alarm
    latencies: tuple[float, ...] = ()  # per hit set while playing: first mark's onset - interval's start (s)

    @property
    def hit_rate(self) -> float:
        return self.hits / self.predicted if self.predicted else math.nan

    @property
    def false_alarms_per_min(self) -> float:
        return self.false_alarms / self.exposure_min if self.exposure_min > 0 else math.nan


def events(marked: list[Interval], predicted: list[Interval], duration: float, *, tolerance: float = 1.5,
           catch: list[Interval] = (), exclude: list[Interval] = ()) -> Events:
    """The event view, by mark onsets: a predicted interval is hit when a mark begins within
    [start, end + tolerance) (the tolerance covers the reaction); its latency is that onset minus
    the interval's start. A mark beginning in no predicted or catch interval so extended is a false
    alarm (also one held on into an interval); the exposure is the time where an onset counts as a
    false alarm: the clip minus those extended intervals and the excluded zones."""
    return EventWindows.of(predicted, duration, tolerance=tolerance, catch=catch, exclude=exclude).events(marked)


@dataclass(frozen=True)
class EventWindows:
    """What :func:`events` needs of one clip version apart from the marks (prepared once per
    version): each predicted interval extended by the tolerance, where an onset is no false alarm,
    and the exposure (minutes)."""

    windows: list[Interval]
    allowed: list[Interval]
    exposure_min: float

    @classmethod
    def of(cls, predicted: list[Interval], duration: float, *, tolerance: float = 1.5, catch: list[Interval] = (),
           exclude: list[Interval] = ()) -> EventWindows:
        windows = [(a, min(duration, b + tolerance)) for a, b in normalize(predicted)]
        allowed = normalize(windows + [(a, min(duration, b + tolerance)) for a, b in normalize(catch)])
        free = subtract(subtract([(0.0, duration)], allowed), exclude)
        return cls(windows, allowed, length(free) / 60.0)

    def events(self, marked: list[Interval]) -> Events:
        """The event view of these marks (as recorded: no lag shift). A latency is a reaction's only
        where the hit's onset was set while the clip played: a repeated viewing's edge set while
        paused (``live`` of :class:`RepeatedMarks`) counts as a hit but gives no latency."""
        onsets = [a for a, _ in normalize(marked)]
        flags = getattr(marked, "live", None)
        live = None if flags is None else {a for (a, _), (on, _) in zip(marked, flags, strict=True) if on}
        hits, latencies = 0, []
        for a, b in self.windows:
            inside = [t for t in onsets if a <= t < b]
            if inside:
                hits += 1
                if live is None or inside[0] in live:
                    latencies.append(inside[0] - a)
        fas = sum(1 for t in onsets if not any(a <= t < b for a, b in self.allowed))
        return Events(hits, len(self.windows), fas, self.exposure_min, tuple(latencies))
