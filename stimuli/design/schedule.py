"""Switch schedules: when a clip shows the predicted face, drawn with a seed under constraints.

Times are seconds from the clip's start. An interval ``(start, end)`` is half open; a predicted
interval's ends are the midpoints of its crossfades (:mod:`stimuli.composition.compose`).

Counterbalancing (:func:`draw_versions`): the clip's eligible time (inside the margins) is cut into
``versions x count`` slots laid out in blocks of ``versions`` consecutive slots; each block gives one
slot to every version, in a random order. A version's predicted interval fills its slot except for
half the minimum gap at each side, so every predicted stretch of one version is captured in all the
others, and together the versions cover most of the eligible time. Catch intervals (attention
checks) are placed afterwards in a version's captured time.

Conditions (:func:`draw_versions` with ``conditions = C > 1``): each predicted interval belongs to
one of C conditions (the systems compared, :mod:`stimuli.composition.conditions`). The k-th interval of version
v (in time order) gets condition ``(k + v) mod C``: a Latin square over slots x conditions, so that
across versions every condition appears at every place of a clip. When the count is a multiple of
C, every condition gets ``count / C`` intervals in each version and the same total time: each
condition's durations are drawn to one total per version. (``check_balanced`` says when it is not
a multiple.) With one condition the draw is exactly the one-system draw.

:func:`latin_square` assigns versions to participant groups: group ``g`` sees clip ``c`` in version
``(c + g) mod versions``, so each participant sees every clip once and each version equally often.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from itertools import pairwise

import numpy as np

from conventions.errors import InputError
from conventions.settings import problems, setting

Interval = tuple[float, float]

CATCH_KINDS = ("freeze", "av_shift")


class ScheduleError(InputError):
    """Schedule constraints that cannot be met, or a schedule that breaks them."""


@dataclass(frozen=True)
class ScheduleParams:
    """Constraints on the predicted and catch intervals of every version of a clip (seconds)."""

    count: int | None = setting(2, ge=1, le=1000)  # predicted intervals per version (or give `fraction`)
    fraction: float | None = setting(None, gt=0, lt=1)  # target fraction of the eligible time predicted
    min_duration: float = setting(2.0, gt=0, le=600, unit="seconds")
    max_duration: float = setting(4.0, gt=0, le=600, unit="seconds")
    min_gap: float = setting(2.0, ge=0, le=600, unit="seconds")  # between two intervals of a version, crossfades in
    margin_start: float = setting(2.0, ge=0, le=600, unit="seconds")  # no interval starts before this
    margin_end: float = setting(1.0, ge=0, le=600, unit="seconds")  # none ends after duration - this
    crossfade: float = setting(0.15, ge=0, le=10, unit="seconds")  # each blend between captured and predicted
    catch: int = setting(0, ge=0, le=100)  # catch intervals per version
    catch_kind: str = setting("freeze", choices=("freeze", "av_shift"))  # the mouth stops / the face lags
    catch_duration: float = setting(1.0, gt=0, le=60, unit="seconds")
    catch_shift: float = setting(0.4, gt=0, le=10, unit="seconds")  # the face's lag in an av_shift catch
    # each condition's share of its predicted time in listening time (the avatar not speaking) within
    # this of the clip's own share, in every version (stimuli.design.speech); none: no balance asked
    speech_balance: float | None = setting(0.35, ge=0, le=1)
    listening_majority: bool = setting(False)  # allow a condition's predicted time to lie mostly in listening

    def as_dict(self) -> dict:
        return asdict(self)

    def check(self, where: str = "schedule") -> None:
        """Raise ScheduleError for parameters out of range or that contradict each other."""
        bad = problems(self, where)
        if bad:
            raise ScheduleError("; ".join(bad))
        errs = []
        if (self.count is None) == (self.fraction is None):
            errs.append("give exactly one of count and fraction")
        if self.count is not None and (not isinstance(self.count, int) or self.count < 1):
            errs.append(f"count = {self.count!r} must be a whole number >= 1")
        if self.fraction is not None and not (0 < self.fraction < 1):
            errs.append(f"fraction = {self.fraction!r} must be in (0, 1)")
        if not (0 < self.min_duration <= self.max_duration):
            errs.append(f"durations must satisfy 0 < min_duration <= max_duration "
                        f"(got {self.min_duration!r}, {self.max_duration!r})")
        if self.crossfade < 0:
            errs.append(f"crossfade = {self.crossfade!r} must be >= 0")
        if self.min_duration <= self.crossfade:
            errs.append(f"min_duration = {self.min_duration!r} s must exceed the crossfade ({self.crossfade!r} s), "
                        "or a predicted interval is all transition")
        if self.min_gap <= self.crossfade:
            errs.append(f"min_gap = {self.min_gap!r} s must exceed the crossfade ({self.crossfade!r} s)")
        if self.margin_start < self.crossfade / 2 or self.margin_end < self.crossfade / 2:
            errs.append("margins must be at least half the crossfade")
        if self.catch < 0:
            errs.append(f"catch = {self.catch!r} must be >= 0")
        if self.catch_kind not in CATCH_KINDS:
            errs.append(f"catch_kind = {self.catch_kind!r}: must be one of {', '.join(CATCH_KINDS)}")
        if self.catch and self.catch_duration <= 0:
            errs.append(f"catch_duration = {self.catch_duration!r} must be > 0")
        if self.catch and self.catch_kind == "av_shift" and not (0 < self.catch_shift <= self.margin_start):
            errs.append(f"catch_shift = {self.catch_shift!r} must be in (0, margin_start]")
        if errs:
            raise ScheduleError(f"{where}: " + "; ".join(errs))


@dataclass(frozen=True)
class Catch:
    start: float
    end: float
    kind: str


@dataclass(frozen=True)
class VersionSchedule:
    """The predicted and catch intervals of one version of a clip."""

    version: int
    predicted: tuple[Interval, ...]
    catch: tuple[Catch, ...] = field(default=())
    conditions: tuple[int, ...] = field(default=())  # condition index of each predicted interval

    def condition_of(self, k: int) -> int:
        return self.conditions[k] if self.conditions else 0


def slot_condition(k: int, version: int, conditions: int) -> int:
    """Condition of the k-th predicted interval (time order) of ``version``: ``(k + version) mod C``."""
    return (k + version) % conditions


def check_balanced(count: int, conditions: int, where: str = "clip") -> None:
    """Raise ScheduleError unless every condition can get the same number of intervals per version."""
    if conditions > 1 and count % conditions:
        raise ScheduleError(f"{where}: {count} predicted interval(s) per version cannot be shared equally by "
                            f"{conditions} conditions; use a count that is a multiple of {conditions}")


def _durations(rng, n: int, total: float, lo: float, hi: float) -> np.ndarray:
    """n durations in [lo, hi] summing to ``total`` (uniform on that polytope, by rejection)."""
    for _ in range(2000):
        d = lo + (total - n * lo) * rng.dirichlet(np.ones(n))
        if d.max() <= hi + 1e-12:
            return d
    return np.full(n, total / n)


def _count_for(params: ScheduleParams, eligible: float) -> tuple[int, float | None]:
    """(intervals per version, target predicted seconds per version or None)."""
    if params.count is not None:
        return params.count, None
    target = params.fraction * eligible
    lo, hi = int(np.ceil(target / params.max_duration - 1e-9)), int(np.floor(target / params.min_duration + 1e-9))
    if lo > hi or hi < 1:
        raise ScheduleError(f"fraction {params.fraction:g} of {eligible:.2f} s is {target:.2f} s, which no whole "
                            f"number of intervals of {params.min_duration:g}-{params.max_duration:g} s adds up to")
    n = int(np.clip(round(target / (0.5 * (params.min_duration + params.max_duration))), max(lo, 1), hi))
    return n, target


def check_feasible(duration: float, params: ScheduleParams, versions: int, where: str = "clip") -> None:
    """Raise ScheduleError, saying by how much, if no schedule can meet the constraints."""
    params.check(where)
    if versions < 1:
        raise ScheduleError(f"{where}: versions = {versions!r} must be >= 1")
    eligible = duration - params.margin_start - params.margin_end
    if eligible <= 0:
        raise ScheduleError(f"{where}: the margins ({params.margin_start:g} + {params.margin_end:g} s) leave no "
                            f"time in a {duration:.2f} s clip")
    n, target = _count_for(params, eligible)
    shortest = versions * n * (params.min_duration + params.min_gap)
    if target is not None:
        shortest = versions * (target + n * params.min_gap)
    if shortest > eligible + 1e-9:
        raise ScheduleError(
            f"{where}: {versions} version(s) x {n} predicted interval(s) need at least {shortest:.2f} s "
            f"(durations >= {params.min_duration:g} s, gaps >= {params.min_gap:g} s) but only {eligible:.2f} s "
            f"lie between the margins of this {duration:.2f} s clip; shorten the intervals or gaps, use fewer "
            "intervals or versions, or a longer clip")


def _balanced_durations(rng, n: int, conditions: int, params: ScheduleParams, target: float | None,
                        version: int) -> list[float]:
    """Durations of a version's n intervals in time order, each condition's summing to one total."""
    per = n // conditions
    total = per * rng.uniform(params.min_duration, params.max_duration) if target is None else target / conditions
    by_condition = [list(_durations(rng, per, total, params.min_duration, params.max_duration))
                    for _ in range(conditions)]
    return [by_condition[slot_condition(k, version, conditions)].pop() for k in range(n)]


def draw_versions(duration: float, params: ScheduleParams, versions: int, seed,
                  catch_within: list[Interval] | None = None, conditions: int = 1) -> list[VersionSchedule]:
    """Counterbalanced schedules for ``versions`` versions of a clip of ``duration`` seconds, each
    predicted interval given one of ``conditions`` conditions (module docstring).

    ``seed``: anything :class:`numpy.random.SeedSequence` accepts (an int or a list of ints); the
    same seed gives the same schedules. ``catch_within``: stretches where catch intervals may lie
    (e.g. the avatar's turns in a dialogue, where a frozen mouth is visible); default: anywhere.
    """
    check_feasible(duration, params, versions)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    lo_t, hi_t = params.margin_start, duration - params.margin_end
    eligible = hi_t - lo_t
    n, target = _count_for(params, eligible)
    g = params.min_gap
    balanced = conditions > 1 and n % conditions == 0
    # durations per version; the slot of an interval is its duration plus the gap
    durations = []
    for v in range(versions):
        if balanced:
            d = _balanced_durations(rng, n, conditions, params, target, v)[::-1]  # popped from the end
        elif target is None:
            d = rng.uniform(params.min_duration, params.max_duration, n)
        else:
            d = _durations(rng, n, target, params.min_duration, params.max_duration)
        durations.append(list(d))
    owner = np.concatenate([rng.permutation(versions) for _ in range(n)])  # version of each slot
    slot_d = np.array([durations[v].pop() for v in owner])
    need = slot_d.sum() + len(slot_d) * g
    if need > eligible:  # drawn durations too long for this clip: shrink all towards the minimum
        excess = need - eligible
        room = slot_d - params.min_duration
        slot_d = slot_d - excess * room / room.sum()
        if target is not None:
            raise ScheduleError(f"fraction {params.fraction:g} does not fit with {versions} versions")
    free = eligible - (slot_d.sum() + len(slot_d) * g)
    spaces = rng.dirichlet(np.ones(len(slot_d) + 1)) * max(free, 0.0)
    predicted: list[list[Interval]] = [[] for _ in range(versions)]
    t = lo_t
    for k, (v, d) in enumerate(zip(owner, slot_d, strict=True)):
        t += spaces[k] + g / 2
        predicted[v].append((float(t), float(t + d)))
        t += d + g / 2
    out = []
    for v in range(versions):
        catches = _draw_catches(rng, predicted[v], lo_t, hi_t, params, catch_within)
        labels = tuple(slot_condition(k, v, conditions) for k in range(len(predicted[v]))) if conditions > 1 else ()
        out.append(VersionSchedule(v, tuple(predicted[v]), catches, labels))
    for s in out:
        validate_schedule(s, duration, params)
    return out


def _draw_catches(rng, predicted: list[Interval], lo_t: float, hi_t: float, params: ScheduleParams,
                  within: list[Interval] | None = None) -> tuple[Catch, ...]:
    """Catch intervals in the version's captured time, ``min_gap`` away from everything else and
    inside one of the ``within`` stretches."""
    within = [(lo_t, hi_t)] if within is None else within
    taken = sorted(predicted)
    out: list[Catch] = []
    for _ in range(params.catch):
        # free stretches where a catch may start
        starts = []
        edges = [(lo_t - params.min_gap, lo_t - params.min_gap)] + sorted(taken) + [(hi_t + params.min_gap,) * 2]
        for (_, a_end), (b_start, _) in pairwise(edges):
            s0, s1 = a_end + params.min_gap, b_start - params.min_gap - params.catch_duration
            for w0, w1 in within:  # the catch must lie inside an allowed stretch
                c0, c1 = max(s0, w0), min(s1, w1 - params.catch_duration)
                if c1 > c0:
                    starts.append((c0, c1))
        if not starts:
            raise ScheduleError(f"no room for catch interval {len(out) + 1} of {params.catch}: the predicted "
                                "intervals and gaps leave no captured stretch long enough")
        lengths = np.array([b - a for a, b in starts])
        a, b = starts[rng.choice(len(starts), p=lengths / lengths.sum())]
        s = float(rng.uniform(a, b))
        out.append(Catch(s, s + params.catch_duration, params.catch_kind))
        taken.append((s, s + params.catch_duration))
    return tuple(sorted(out, key=lambda c: c.start))


def validate_schedule(s: VersionSchedule, duration: float, params: ScheduleParams) -> None:
    """Raise ScheduleError if ``s`` breaks a constraint (used on every drawn schedule)."""
    eps = 1e-9
    if params.count is not None and len(s.predicted) != params.count:
        raise ScheduleError(f"version {s.version}: {len(s.predicted)} predicted intervals, expected {params.count}")
    for a, b in s.predicted:
        if not (params.min_duration - 1e-6 <= b - a <= params.max_duration + 1e-6):
            raise ScheduleError(f"version {s.version}: interval {a:.3f}-{b:.3f} s lasts {b - a:.3f} s")
    everything = sorted([*s.predicted, *((c.start, c.end) for c in s.catch)])
    for a, b in everything:
        if a < params.margin_start - eps or b > duration - params.margin_end + eps:
            raise ScheduleError(f"version {s.version}: interval {a:.3f}-{b:.3f} s is inside a margin")
    for (_, e0), (s1, _) in pairwise(everything):
        if s1 - e0 < params.min_gap - 1e-6:
            raise ScheduleError(f"version {s.version}: gap {e0:.3f}-{s1:.3f} s is shorter than {params.min_gap:g} s")


def latin_square(n_clips: int, versions: int) -> list[list[int]]:
    """Version of each clip per participant group: ``out[g][c] = (c + g) % versions``."""
    return [[(c + g) % versions for c in range(n_clips)] for g in range(versions)]


def predicted_coverage(schedules: list[VersionSchedule], duration: float, params: ScheduleParams,
                       step: float = 0.01) -> float:
    """Fraction of the eligible time that is predicted in at least one version (sampled every ``step`` s)."""
    t = np.arange(params.margin_start, duration - params.margin_end, step)
    hit = np.zeros(len(t), bool)
    for s in schedules:
        for a, b in s.predicted:
            hit |= (t >= a) & (t < b)
    return float(hit.mean()) if len(t) else 0.0
