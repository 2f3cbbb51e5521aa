"""Switch schedules, counterbalancing, crossfades and the idle layer (pure functions)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stimuli.composition.compose import compose, frame_range, raised_cosine, switch_weight, transition_zones
from stimuli.composition.idle import blink_times, blink_track, synthetic_head_motion
from stimuli.design.schedule import (
    ScheduleError,
    ScheduleParams,
    check_feasible,
    draw_versions,
    latin_square,
    predicted_coverage,
)
from stimuli.design.study import IdleParams


def _brute_overlap(a, b, step=1e-3):
    """Seconds shared by two interval lists, by sampling (independent of the code under test)."""
    if not a or not b:
        return 0.0
    t = np.arange(0, max(x for _, x in a + b) + 1, step)
    ina = np.zeros(len(t), bool)
    inb = np.zeros(len(t), bool)
    for s, e in a:
        ina |= (t >= s) & (t < e)
    for s, e in b:
        inb |= (t >= s) & (t < e)
    return float((ina & inb).sum() * step)


params_strategy = st.builds(
    ScheduleParams,
    count=st.integers(1, 4),
    min_duration=st.floats(0.5, 2.0),
    max_duration=st.floats(2.0, 5.0),
    min_gap=st.floats(0.5, 3.0),
    margin_start=st.floats(0.5, 3.0),
    margin_end=st.floats(0.5, 2.0),
    crossfade=st.floats(0.0, 0.4),
    catch=st.integers(0, 2),
    catch_duration=st.floats(0.3, 1.5),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(params=params_strategy, duration=st.floats(8.0, 120.0), versions=st.integers(1, 4),
       seed=st.integers(0, 2**32 - 1))
def test_schedules_respect_every_constraint(params, duration, versions, seed):
    assume(params.min_duration > params.crossfade and params.min_gap > params.crossfade)
    try:
        check_feasible(duration, params, versions)
    except ScheduleError:
        assume(False)
    try:
        schedules = draw_versions(duration, params, versions, seed)
    except ScheduleError as exc:
        assert "catch" in str(exc)  # only catch placement may fail on a feasible predicted layout
        return
    assert [s.version for s in schedules] == list(range(versions))
    for s in schedules:
        assert len(s.predicted) == params.count
        assert len(s.catch) == params.catch
        everything = sorted(list(s.predicted) + [(c.start, c.end) for c in s.catch])
        for a, b in s.predicted:
            assert params.min_duration - 1e-6 <= b - a <= params.max_duration + 1e-6
        for a, b in everything:
            assert a >= params.margin_start - 1e-9 and b <= duration - params.margin_end + 1e-9
        for (_, e0), (s1, _) in pairwise(everything):
            assert s1 - e0 >= params.min_gap - 1e-6
    # counterbalancing: no moment is predicted in two versions
    for i in range(versions):
        for j in range(i + 1, versions):
            assert _brute_overlap(list(schedules[i].predicted), list(schedules[j].predicted)) < 2e-3


def test_schedules_are_deterministic_for_a_seed_and_differ_between_seeds():
    p = ScheduleParams(count=3, catch=1)
    a = draw_versions(40.0, p, 3, [5, 1])
    assert a == draw_versions(40.0, p, 3, [5, 1])
    assert a != draw_versions(40.0, p, 3, [5, 2])


def test_counterbalancing_covers_the_clip_across_versions():
    # long intervals and short gaps: the versions together predict most of the eligible time, and
    # every predicted stretch of one version is captured in the others
    p = ScheduleParams(count=3, min_duration=3.0, max_duration=4.0, min_gap=1.0, margin_start=1.0, margin_end=1.0)
    for seed in range(20):
        schedules = draw_versions(30.0, p, 2, seed)
        cover = predicted_coverage(schedules, 30.0, p)
        assert cover > 0.7
        predicted_time = [sum(b - a for a, b in s.predicted) for s in schedules]
        assert all(t > 8.9 for t in predicted_time)


def test_fraction_mode_hits_the_target():
    p = ScheduleParams(count=None, fraction=0.25, min_duration=1.5, max_duration=4.0, min_gap=1.5)
    for seed in range(10):
        for s in draw_versions(60.0, p, 2, seed):
            assert sum(b - a for a, b in s.predicted) == pytest.approx(0.25 * (60.0 - 3.0), abs=1e-6)


def test_catch_intervals_stay_inside_the_allowed_stretches():
    p = ScheduleParams(count=2, catch=2, catch_duration=0.8, min_gap=1.0, max_duration=3.0)
    speech = [(0.0, 12.0), (18.0, 40.0)]
    for seed in range(20):
        for s in draw_versions(40.0, p, 2, seed, catch_within=speech):
            for c in s.catch:
                assert any(a <= c.start and c.end <= b for a, b in speech)


@pytest.mark.parametrize("kw, duration, versions, needle", [
    (dict(count=5), 20.0, 2, "need at least"),
    (dict(margin_start=10.0, margin_end=10.0), 20.0, 1, "leave no time"),
    (dict(min_duration=0.1, crossfade=0.15), 60.0, 1, "must exceed the crossfade"),
    (dict(count=None, fraction=None), 60.0, 1, "exactly one of count and fraction"),
    (dict(catch_kind="wobble"), 60.0, 1, "catch_kind"),
    (dict(min_duration=5.0, max_duration=3.0), 60.0, 1, "min_duration <= max_duration"),
])
def test_impossible_constraints_are_refused_with_the_reason(kw, duration, versions, needle):
    with pytest.raises(ScheduleError, match=needle):
        draw_versions(duration, ScheduleParams(**kw), versions, 0)


def test_latin_square_is_balanced():
    for n_clips, versions in [(2, 2), (3, 2), (6, 3), (4, 4), (5, 3)]:
        square = np.array(latin_square(n_clips, versions))
        assert square.shape == (versions, n_clips)
        # each participant group sees every clip once; each version of a clip is seen by one group
        for c in range(n_clips):
            assert sorted(square[:, c]) == list(range(versions))
        # within a group, versions are used as evenly as possible
        for row in square:
            counts = np.bincount(row, minlength=versions)
            assert counts.max() - counts.min() <= 1


# --- crossfades and composition ---

def test_raised_cosine_is_continuous_with_a_continuous_slope():
    u = np.linspace(-0.5, 1.5, 20001)
    f = raised_cosine(u)
    assert f[0] == 0 and f[-1] == 1 and np.all(np.diff(f) >= 0)
    step = u[1] - u[0]
    assert np.abs(np.diff(f)).max() < 2 * step  # no jump (slope <= pi/2)
    slope = np.diff(f) / step
    assert np.abs(np.diff(slope)).max() < 0.01  # the slope has no jump either (0 at both ends)


def test_switch_weight_is_continuous_and_half_at_the_nominal_ends():
    intervals = [(2.0, 4.0), (6.5, 9.0)]
    t = np.arange(0, 12, 1e-4)
    a = switch_weight(t, intervals, 0.15)
    assert np.abs(np.diff(a)).max() < 0.01
    for s, e in intervals:
        assert switch_weight(np.array([s, e]), intervals, 0.15) == pytest.approx([0.5, 0.5])
        assert switch_weight(np.array([0.5 * (s + e)]), intervals, 0.15)[0] == 1.0
    zones = transition_zones(intervals, 0.15)
    outside = np.ones(len(t), bool)
    for s, e in intervals + zones:
        outside &= ~((t >= min(s, e)) & (t < max(s, e)))
    outside &= ~np.any([(t >= zs) & (t < ze) for zs, ze in zones], axis=0)
    assert np.all(a[outside & (t < 1.9)] == 0)
    inner = (t > 2.08) & (t < 3.92)
    assert np.all(a[inner] == 1)


def _track(weights, names, fps=30.0):
    from model.tracks.track import WeightTrack

    return WeightTrack(np.asarray(weights, np.float32), names, fps)


def test_compose_switches_only_the_driven_shapes_inside_the_intervals():
    rng = np.random.default_rng(0)
    names = ("jawOpen", "mouthClose", "browInnerUp")
    cap = _track(rng.uniform(0, 0.5, (300, 3)), names)
    pred = _track(rng.uniform(0.5, 1.0, (300, 2)), names[:2])
    out = compose(cap, pred, names[:2], [(3.0, 6.0)], crossfade=0.2)
    first, stop = frame_range((3.0 + 0.1, 6.0 - 0.1), 30.0)
    np.testing.assert_array_equal(out.weights[:, 2], cap.weights[:, 2])  # not driven: captured
    np.testing.assert_allclose(out.weights[first:stop, :2], pred.weights[first:stop], atol=1e-6)
    a0, _ = frame_range((3.0 - 0.1, 3.0), 30.0)
    _, b1 = frame_range((6.0, 6.0 + 0.1), 30.0)
    np.testing.assert_array_equal(out.weights[:a0], cap.weights[:a0])
    np.testing.assert_array_equal(out.weights[b1:], cap.weights[b1:])


def test_catch_artifacts():
    from stimuli.design.schedule import Catch

    t = np.arange(300) / 30.0
    jaw = 0.5 + 0.4 * np.sin(2 * np.pi * t)
    cap = _track(np.c_[jaw], ("jawOpen",))
    pred = cap
    frozen = compose(cap, pred, ("jawOpen",), [], 0.15, [Catch(4.0, 5.0, "freeze")])
    f0, f1 = frame_range((4.0, 5.0), 30.0)
    assert np.all(frozen.weights[f0:f1, 0] == frozen.weights[f0, 0])
    assert np.array_equal(frozen.weights[:f0], cap.weights[:f0])
    shifted = compose(cap, pred, ("jawOpen",), [], 0.15, [Catch(4.0, 5.0, "av_shift")], shift=0.4)
    np.testing.assert_allclose(shifted.weights[f0:f1, 0], cap.weights[f0 - 12:f1 - 12, 0])


def test_frame_range_is_half_open_on_frame_times():
    assert frame_range((1.0, 2.0), 30.0) == (30, 60)
    assert frame_range((1.01, 2.01), 30.0) == (31, 61)
    assert frame_range((0.0, 0.0), 30.0) == (0, 0)


# --- idle layer ---

def test_blinks_have_a_realistic_rate_and_duration():
    p = IdleParams(blink_rate_per_min=17.0, blink_min_s=0.15, blink_max_s=0.3)
    rng = np.random.default_rng(1)
    blinks = blink_times(3600.0, p, rng)
    assert 15.0 <= len(blinks) / 60.0 <= 19.0
    assert all(0.15 <= length <= 0.3 for _, length in blinks)
    starts = np.array([s for s, _ in blinks])
    assert np.diff(starts).min() >= 0.8 - 1e-9
    track = blink_track(900, 30.0, p, np.random.default_rng(2))
    w = track.weights
    assert track.names == ("eyeBlinkLeft", "eyeBlinkRight")
    assert np.array_equal(w[:, 0], w[:, 1]) and w.max() > 0.95 and w.min() == 0.0


def test_synthetic_head_motion_is_small_smooth_and_seeded():
    p = IdleParams(head_motion_deg=1.2, head_motion_hz=0.5)
    poses = synthetic_head_motion(600, 30.0, p, np.random.default_rng(3))
    from scipy.spatial.transform import Rotation

    angles = Rotation.from_matrix(poses[:, :3, :3]).as_euler("YXZ", degrees=True)
    assert angles.std(axis=0).max() == pytest.approx(1.2, rel=1e-6)
    assert np.abs(np.diff(angles, axis=0)).max() < 0.3  # degrees per frame: smooth
    again = synthetic_head_motion(600, 30.0, p, np.random.default_rng(3))
    np.testing.assert_array_equal(poses, again)


# --- conditions: balance rules (stimuli.design.schedule module docstring) ---

@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(conditions=st.integers(2, 4), per=st.integers(1, 2), versions=st.integers(1, 6),
       duration=st.floats(20.0, 200.0), seed=st.integers(0, 2**32 - 1), crossfade=st.floats(0.0, 0.3))
def test_conditions_get_equal_counts_equal_time_and_rotate_over_slots(conditions, per, versions, duration, seed,
                                                                     crossfade):
    params = ScheduleParams(count=conditions * per, min_duration=1.0, max_duration=3.0, min_gap=1.0,
                            margin_start=1.0, margin_end=1.0, crossfade=crossfade)
    try:
        check_feasible(duration, params, versions)
    except ScheduleError:
        assume(False)
    out = draw_versions(duration, params, versions, seed, conditions=conditions)
    for s in out:
        assert len(s.conditions) == len(s.predicted) == conditions * per
        counts = np.bincount(s.conditions, minlength=conditions)
        assert (counts == per).all()
        totals = np.zeros(conditions)
        for (a, b), c in zip(s.predicted, s.conditions, strict=True):
            totals[c] += b - a
        assert totals.max() - totals.min() < 1e-6  # each condition's durations drawn to one total
        # the k-th interval (in time order) of version v has condition (k + v) mod C
        order = np.argsort([a for a, _ in s.predicted])
        assert [s.conditions[i] for i in order] == [(k + s.version) % conditions for k in range(len(order))]
    if versions % conditions == 0:
        # across versions every slot place shows every condition equally often
        for k in range(conditions * per):
            seen = np.bincount([s.conditions[k] for s in out], minlength=conditions)
            assert (seen == versions // conditions).all()


def test_one_condition_draws_exactly_the_one_system_schedule():
    """The draw of a study that names no conditions, pinned to what the code drew before conditions
    existed (e588d65): seed (11, 0), a 7 s clip, 2 versions, the tiny study's schedule."""
    params = ScheduleParams(count=1, min_duration=1.5, max_duration=2.0, min_gap=1.0, margin_start=1.0,
                            margin_end=0.5, catch=1, catch_duration=0.6)
    out = draw_versions(7.0, params, 2, (11, 0))
    assert out == draw_versions(7.0, params, 2, (11, 0), conditions=1)
    assert [s.conditions for s in out] == [(), ()]
    assert [[tuple(round(x, 6) for x in iv) for iv in s.predicted] for s in out] == PINNED_ONE_CONDITION


def test_an_unbalanced_count_is_refused_with_the_multiple_to_use():
    from stimuli.design.schedule import check_balanced

    with pytest.raises(ScheduleError, match="multiple of 3"):
        check_balanced(4, 3, "clips[0].schedule")
    check_balanced(6, 3)
    check_balanced(1, 1)


PINNED_ONE_CONDITION = [[(4.257282, 5.821567)], [(1.502156, 3.251795)]]  # printed by e588d65's draw_versions
