"""Exact interval arithmetic and eqs. 7-8, against hand-made cases and brute-force sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.scoring.intervals import clip, complement, intersect, length, normalize, shift, subtract
from analysis.scoring.viewings import first_viewing_marks, rates, repeated_viewing_marks


def test_hand_made_cases():
    # touching intervals merge; nested ones vanish into the outer; empty and reversed ones
    assert normalize([(1, 2), (2, 3)]) == [(1, 3)]
    assert normalize([(1, 5), (2, 3)]) == [(1, 5)]
    assert normalize([(4, 4), (3, 2)]) == [(2, 3)]
    assert normalize([]) == []
    assert intersect([(0, 2), (3, 5)], [(1, 4)]) == [(1, 2), (3, 4)]
    assert intersect([(0, 1)], [(1, 2)]) == []  # touching: nothing shared
    assert subtract([(0, 10)], [(2, 3), (5, 6)]) == [(0, 2), (3, 5), (6, 10)]
    assert subtract([(2, 3)], [(0, 10)]) == []
    assert complement([(1, 2)], 0, 3) == [(0, 1), (2, 3)]
    assert clip([(-1, 1), (9, 12)], 0, 10) == [(0, 1), (9, 10)]  # marks past the clip's end
    assert shift([(0.2, 1.0), (3, 4)], -0.5, 0, 10) == [(0, 0.5), (2.5, 3.5)]  # lag past 0 clips
    assert length([(0, 1), (0.5, 2)]) == 2.0


def test_rates_by_hand():
    predicted = [(2.0, 4.0), (6.0, 7.0)]  # 3 s predicted in a 10 s clip
    marked = [(2.5, 3.5), (8.0, 9.0)]  # 1 s inside, 1 s outside
    r = rates(marked, predicted, 10.0)
    assert r.detection == pytest.approx(1 / 3) and r.ambiguity == pytest.approx(1 / 7)
    # a 0.5 s reaction lag moves the marks earlier: [2, 3) and [7.5, 8.5)
    r = rates(marked, predicted, 10.0, lag=0.5)
    assert r.detection == pytest.approx(1 / 3) and r.ambiguity == pytest.approx(1 / 7)
    # excluding the transitions (0.1 s around each boundary) shrinks both P and C
    zones = [(1.95, 2.05), (3.95, 4.05), (5.95, 6.05), (6.95, 7.05)]
    r = rates(marked, predicted, 10.0, exclude=zones)
    assert r.predicted_s == pytest.approx(3.0 - 0.2) and r.captured_s == pytest.approx(7.0 - 0.2)
    assert math.isnan(rates(marked, [], 10.0).detection)


ivs = st.lists(st.tuples(st.floats(-2, 12), st.floats(-2, 12)), max_size=6)


@settings(max_examples=200, deadline=None)
@given(marked=ivs, predicted=ivs, exclude=ivs, lag=st.floats(0, 1.5))
def test_rates_equal_brute_force_sampling(marked, predicted, exclude, lag):
    duration, step = 10.0, 1e-3
    t = (np.arange(int(duration / step)) + 0.5) * step  # sample midpoints

    def inside(intervals, x):
        m = np.zeros(len(x), bool)
        for a, b in intervals:
            a, b = min(a, b), max(a, b)
            m |= (x >= a) & (x < b)
        return m

    u = inside(marked, t + lag)
    ex = inside(exclude, t)
    p = inside(predicted, t) & ~ex
    c = ~inside(predicted, t) & ~ex
    r = rates(marked, predicted, duration, lag=lag, exclude=exclude)
    tol = 4 * 6 * step  # each interval end can shift the sampled count by one sample
    if p.sum() * step > 0.1:
        assert r.detection == pytest.approx((u & p).sum() / p.sum(), abs=tol / (p.sum() * step))
    if c.sum() * step > 0.1:
        assert r.ambiguity == pytest.approx((u & c).sum() / c.sum(), abs=tol / (c.sum() * step))


def _rec(event, clip, phase, us=None, **data):
    return {"event": event, "clip": clip, "phase": phase, "media_time_us": us, "data": data}


def test_marks_from_log_records():
    records = [_rec("clip_start", "a", "first", 0), _rec("mark_press", "a", "first", 1_000_000),
               _rec("mark_release", "a", "first", 1_500_000), _rec("mark_press", "b", "first", 100),
               _rec("mark_press", "a", "first", 3_000_000), _rec("mark_release", "a", "first", 3_250_000),
               _rec("mark_press", "a", "first", 5_000_000),  # never released: the session was killed
               _rec("intervals_final", "a", "repeated", intervals_us=[[2_000_000, 2_500_000]]),
               _rec("intervals_final", "a", "repeated", intervals_us=[[1_000_000, 1_200_000]])]
    assert first_viewing_marks(records, "a") == [(1.0, 1.5), (3.0, 3.25)]
    assert repeated_viewing_marks(records, "a") == [(1.0, 1.2)]  # the last confirmation counts
    assert repeated_viewing_marks(records, "b") is None


def _key(tmp_path, stimulus_set="set1"):
    """A key in the stimuli key format with one item in two versions and a practice clip."""

    from stimuli.bundle.key import key_document, key_entry, write_key

    def entry(sid, version, predicted, practice=False):
        trans = [(x - 0.075, x + 0.075) for p in predicted for x in p]
        return key_entry(sid, "p01" if practice else "c01", "mono", version, practice, 10.0, 300, 30.0, seed=[1, 0],
                         sha256=sid * 4, predicted=predicted, transitions=trans)

    key = key_document("t", stimulus_set, 1, 2, [entry("sa", 0, [(2.0, 4.0)]), entry("sb", 1, [(6.0, 8.0)]),
                                                  entry("sp", 0, [(3.0, 5.0)], practice=True)],
                       latin_square=[], groups=[])
    return write_key(tmp_path, key)


def _session(folder, pid, marks_first, marks_repeated, *, clip="sa", complete=True, stimulus_set="set1"):
    from study_app.protocol.log import SessionLog

    with SessionLog.create(folder, pid, 1, stimulus_set) as log:
        log.write("session_start", group=1)
        log.write("consent", accepted=True)
        log.write("clip_start", clip=clip, clip_sha256=clip * 4, phase="first", media_time_us=0)
        for a, b in marks_first:
            log.write("mark_press", clip=clip, clip_sha256=clip * 4, phase="first", media_time_us=int(a * 1e6))
            log.write("mark_release", clip=clip, clip_sha256=clip * 4, phase="first", media_time_us=int(b * 1e6))
        if complete:
            log.write("clip_end", clip=clip, clip_sha256=clip * 4, phase="first", media_time_us=10_000_000)
            log.write("intervals_final", clip=clip, clip_sha256=clip * 4, phase="repeated",
                      intervals_us=[[int(a * 1e6), int(b * 1e6)] for a, b in marks_repeated])
            log.write("session_end", reason="completed")
        return log.path


def test_score_table_from_a_key_and_logs(tmp_path):
    from analysis.scoring.load import load_sessions
    from analysis.scoring.table import score_table

    key = _key(tmp_path)
    logs = tmp_path / "logs"
    _session(logs, "P001", [(2.5, 3.5)], [(2.0, 4.0), (8.0, 9.0)])
    _session(logs, "P002", [(6.5, 7.0)], [], clip="sb", complete=False)
    s = load_sessions(key, logs)
    assert [str(x) for x in s.incomplete] == ["P002 session 1"]
    t = score_table(s, lag=0.0).set_index(["participant", "phase"])
    first = t.loc[("P001", "first")]
    assert first["detection"] == pytest.approx(1.0 / (2.0 - 0.15))  # P without its transition zones
    assert first["ambiguity"] == 0.0
    rep = t.loc[("P001", "repeated")]
    assert rep["detection"] == pytest.approx(1.0) and rep["ambiguity"] == pytest.approx(1.0 / (8.0 - 0.15))
    assert t.loc[("P002", "first")]["excluded"] == "interrupted"  # started, never ended
    assert t.loc[("P002", "repeated")]["excluded"] == "not completed"
    lagged = score_table(s, lag=0.5).set_index(["participant", "phase"]).loc[("P001", "first")]
    assert lagged["detection"] == pytest.approx((3.0 - 2.075) / (2.0 - 0.15))


def test_mismatched_and_duplicate_logs_are_refused(tmp_path):
    import shutil

    from analysis.scoring.load import StudyMismatchError, load_sessions
    from study_app.protocol.log import LogError

    key = _key(tmp_path)
    logs = tmp_path / "logs"
    path = _session(logs, "P001", [(2.5, 3.5)], [])
    (tmp_path / "again" / "P001").mkdir(parents=True)
    shutil.copy(path, tmp_path / "again" / "P001" / path.name)  # the same file in a second folder
    with pytest.raises(StudyMismatchError, match="duplicates"):
        load_sessions(key, [logs, tmp_path / "again"], strict=True)
    # without strict: the copy later in path order (again/ < logs/) is left out, naming the other
    (x,) = load_sessions(key, [logs, tmp_path / "again"]).excluded
    assert x.files == (path,) and f"duplicates {tmp_path / 'again' / 'P001' / path.name}" in x.reason
    shutil.copy(path, path.with_name("copy.jsonl"))  # a renamed copy: its chain's first link is the name
    with pytest.raises(LogError, match="copy.jsonl:1: the hash chain breaks here"):
        load_sessions(key, logs, strict=True)
    (x,) = load_sessions(key, logs).excluded
    assert x.files == (path.with_name("copy.jsonl"),) and "copy.jsonl:1: the hash chain breaks here" in x.reason
    other = tmp_path / "other"
    _session(other, "P003", [], [], stimulus_set="set2")
    with pytest.raises(StudyMismatchError, match="another build"):
        load_sessions(key, other, strict=True)
    assert "another build" in load_sessions(key, other).excluded[0].reason


def test_dprime_matches_a_published_calculator():
    """Perlman's |STAT dprime(1) manual (October 1985), EXAMPLE: `dprime .7 .4` prints
    d' 0.78 and beta 0.90 (from cd.textfiles.com/pcsig08/901_1000/DISK0992/DPRIME.MAN)."""
    from analysis.scoring.sdt import dprime

    r = dprime(7, 10, 4, 10, correction="none")
    assert round(r.d, 2) == 0.78 and round(r.beta, 2) == 0.90
    assert r.c == pytest.approx(-(0.5244005 - 0.2533471) / 2, abs=1e-6)


def test_loglinear_correction_keeps_extreme_rates_finite():
    from analysis.scoring.sdt import dprime

    r = dprime(10, 10, 0, 10)
    assert r.hit_rate == pytest.approx(10.5 / 11) and r.fa_rate == pytest.approx(0.5 / 11)
    assert math.isfinite(r.d) and r.d > 3 and r.c == pytest.approx(0.0, abs=1e-12)


def test_segment_counts_by_hand():
    from analysis.scoring.sdt import segment_counts

    predicted = [(2.0, 4.0), (6.5, 7.2)]  # segments 2, 3 signal; 6 (0.5 s) signal; 7 (0.2 s) neither
    marked = [(2.2, 2.4), (8.5, 8.6), (7.1, 7.15)]
    c = segment_counts(marked, predicted, 10.0)
    assert (c.signals, c.noises) == (3, 6)  # noise: 0, 1, 4, 5, 8, 9
    assert (c.hits, c.false_alarms) == (1, 1)  # segment 2; segment 8 (segment 7 is neither)
    lagged = segment_counts([(3.2, 3.4)], predicted, 10.0, lag=1.0)
    assert lagged.hits == 1  # moved into segment 2


def test_sdt_columns_lag_sweep_and_catch_checks(tmp_path):
    import json

    from analysis.scoring.load import load_sessions
    from analysis.scoring.table import attentive, catch_table, lag_sweep, score_table

    key = _key(tmp_path)
    doc = json.loads(key.read_text())
    doc["stimuli"][0]["catch"] = [{"start_s": 7.0, "end_s": 8.0, "start_frame": 210, "end_frame": 240,
                                   "kind": "freeze"}]
    key.write_text(json.dumps(doc))
    logs = tmp_path / "logs"
    _session(logs, "P001", [(2.5, 3.5), (8.2, 8.6)], [(2.0, 4.0)])  # catch at 7-8 s marked at 8.2 s
    _session(logs, "P002", [(3.0, 3.4)], [], clip="sa")  # never marks the catch
    s = load_sessions(key, logs)
    t = score_table(s, lag=0.0).set_index(["participant", "phase"])
    row = t.loc[("P001", "first")]
    # signal segments [2, 3) and [3, 4), both overlapped by the mark at 2.5-3.5 s; the catch
    # interval and the 1.5 s after it (7-9.5 s) are excluded, so segments 7 and 8 are gone, the
    # noise segments are 0, 1, 4, 5, 6 and [9.5, 10), and the response to the catch at 8.2-8.6 s
    # is no false alarm
    assert (row["signals"], row["hits"], row["noises"], row["false_alarms"]) == (2, 2, 6, 0)
    assert row["dprime"] > 0
    assert row["captured_s"] == pytest.approx(10.0 - 2.0 - 2.5 - 0.15)  # minus P, the catch zone, transitions outside P
    wide = score_table(s, lag=0.0, tolerance_s=0.0).set_index(["participant", "phase"]).loc[("P001", "first")]
    assert (wide["noises"], wide["false_alarms"]) == (7, 1)  # catch zone = the catch interval alone: 8.2 s counts
    assert (row["event_hits"], row["event_predicted"], row["event_false_alarms"]) == (1, 1, 0)  # 8.2 s: catch
    sweep = lag_sweep(s, lags=(0.0, 0.5))
    assert list(sweep["lag_s"]) == [0.0, 0.0, 0.5, 0.5] and set(sweep["phase"]) == {"first", "repeated"}
    catches = catch_table(s)
    first = catches[catches["phase"] == "first"].set_index("participant")["hit"]
    assert bool(first["P001"]) and not bool(first["P002"])
    assert attentive(catches, 0.5) == {"P001"}


def test_event_view_by_hand():
    from analysis.scoring.viewings import events

    predicted = [(2.0, 4.0), (10.0, 12.0), (20.0, 21.0)]
    marked = [(4.8, 5.2),   # 0.8 s after the first interval ended: within 1.5 s, a hit
              (30.0, 31.0),  # far from everything: a false alarm
              (40.5, 41.0),  # just after the catch at 40-40.5 s: not a false alarm
              (50.0, 50.5)]  # a false alarm
    e = events(marked, predicted, 60.0, tolerance=1.5, catch=[(40.0, 40.5)])
    assert (e.hits, e.predicted, e.false_alarms) == (1, 3, 2)
    assert e.hit_rate == pytest.approx(1 / 3)
    # exposure: the clip minus the predicted intervals extended by 1.5 s (3.5 + 3.5 + 2.5 s) and
    # the catch interval so extended (2 s)
    assert e.exposure_min == pytest.approx((60.0 - 9.5 - 2.0) / 60)
    assert e.latencies == pytest.approx((4.8 - 2.0,))
    assert e.false_alarms_per_min == pytest.approx(2 / ((60.0 - 11.5) / 60))
    assert events([], predicted, 60.0).hits == 0 and math.isnan(events([], [], 0.0).hit_rate)


def test_a_mark_ending_on_a_segment_edge_marks_only_the_segment_before_it():
    from analysis.scoring.sdt import segment_counts

    predicted = [(2.0, 3.0)]  # segment 2 signal; the others noise
    before = segment_counts([(1.5, 2.0)], predicted, 10.0)  # [1.5, 2.0): segment 1 only
    assert (before.hits, before.false_alarms) == (0, 1)
    after = segment_counts([(2.0, 2.5)], predicted, 10.0)  # [2.0, 2.5): segment 2 only
    assert (after.hits, after.false_alarms) == (1, 0)
    # a clip a hair longer than 3 segments has 3 (the rule's 1e-9 tolerance): a mark to its very end
    tail = segment_counts([(2.5, 3.0 + 1e-12)], [(2.0, 3.0 + 1e-12)], 3.0 + 1e-12)
    assert (tail.signals, tail.hits, tail.noises, tail.false_alarms) == (1, 1, 2, 0)


normal_sets = ivs.map(normalize)


@settings(max_examples=300, deadline=None)
@given(x=normal_sets, y=normal_sets)
def test_intersect_of_normal_sets_equals_every_pairwise_overlap(x, y):
    """The fast path (no checks) against the definition: every pair's overlap, sorted; the result normal."""
    from analysis.scoring.intervals import intersect_normal, length_normal

    got = intersect_normal(x, y)
    want = sorted((max(a, c), min(b, d)) for a, b in x for c, d in y if max(a, c) < min(b, d))
    assert got == want == intersect(x, y)
    assert all(b1 < a2 for (_, b1), (a2, _) in zip(got, got[1:], strict=False))  # disjoint, not touching
    assert length_normal(got) == pytest.approx(sum(b - a for a, b in want))


def _segment_counts_by_loop(marked, predicted, duration, lag, exclude, segment_s):
    """A direct loop over segments with the interval functions (the rule in analysis.scoring.sdt's docstring)."""
    u = shift(marked, -lag, 0.0, duration)
    hits = signals = fas = noises = 0
    for k in range(int(math.ceil(duration / segment_s - 1e-9))):
        seg = subtract([(k * segment_s, min(duration, (k + 1) * segment_s))], exclude)
        scored = length(seg)
        if scored <= 0:
            continue
        p = length(intersect(seg, predicted)) / scored
        marked_seg = length(intersect(seg, u)) > 0
        if p >= 0.5:
            signals, hits = signals + 1, hits + marked_seg
        elif p == 0:
            noises, fas = noises + 1, fas + marked_seg
    return hits, signals, fas, noises


@settings(max_examples=200, deadline=None)
@given(marked=ivs, predicted=ivs, exclude=ivs, lag=st.floats(0, 1.5), segment_s=st.sampled_from([0.5, 1.0, 1.3]))
def test_vectorised_segment_counts_equal_a_loop(marked, predicted, exclude, lag, segment_s):
    from analysis.scoring.sdt import segment_counts

    c = segment_counts(marked, predicted, 10.0, lag=lag, exclude=exclude, segment_s=segment_s)
    assert (c.hits, c.signals, c.false_alarms, c.noises) == _segment_counts_by_loop(
        marked, predicted, 10.0, lag, exclude, segment_s)


def test_a_session_run_twice_is_refused_but_a_resumed_one_is_not(tmp_path):
    from analysis.scoring.load import StudyMismatchError, load_sessions
    from study_app.protocol.log import SessionLog

    key = _key(tmp_path)
    logs = tmp_path / "logs"
    first = _session(logs, "P001", [(2.5, 3.5)], [], complete=False)
    with SessionLog.create(logs, "P001", 1, "set1") as log:  # resumes the first log, as the app does
        log.write("session_start", group=1, resumes=[str(first)])
        log.write("session_end", reason="completed")
    assert len(load_sessions(key, logs).logs) == 2
    again = _session(logs, "P001", [(6.0, 7.0)], [])  # started afresh: a second run of session 1
    with pytest.raises(StudyMismatchError, match="started afresh"):
        load_sessions(key, logs, strict=True)
    s = load_sessions(key, logs)  # the conflicting start is left out; the consistent chain is scored
    (x,) = s.excluded
    assert x.files == (again,) and "started afresh" in x.reason and len(s.logs) == 2


def test_repeated_viewing_lag_moves_only_the_edges_set_while_playing():
    """By hand: [1.0, 2.0] set while paused, [4.0 (live), 5.0 (paused)], [7.0, 8.0] both live; a
    lag of 0.5 s gives [1, 2], [3.5, 5], [6.5, 7.5]. A log without edges_live moves every edge."""
    from analysis.scoring.viewings import lagged

    rec = {"event": "intervals_final", "clip": "c", "data": {
        "intervals_us": [[4_000_000, 5_000_000], [1_000_000, 2_000_000], [7_000_000, 8_000_000]],
        "edges_live": [[True, False], [False, False], [True, True]]}}
    marks = repeated_viewing_marks([rec], "c")
    assert list(marks) == [(1.0, 2.0), (4.0, 5.0), (7.0, 8.0)]
    assert marks.live == [(False, False), (True, False), (True, True)]
    moved, shift = lagged(marks, "repeated", 0.9, lag_repeated=0.5)
    assert moved == [(1.0, 2.0), (3.5, 5.0), (6.5, 7.5)] and shift == 0.0
    first, shift = lagged([(1.0, 2.0)], "first", 0.9, lag_repeated=0.5)
    assert first == [(1.0, 2.0)] and shift == 0.9  # the first viewing's lag, applied by rates()
    old = {"event": "intervals_final", "clip": "c", "data": {"intervals_us": [[1_000_000, 2_000_000]]}}
    assert lagged(repeated_viewing_marks([old], "c"), "repeated", 0.5)[0] == [(0.5, 1.5)]
    # touching intervals merge; the merged one keeps its outer edges' flags
    touch = {"event": "intervals_final", "clip": "c", "data": {
        "intervals_us": [[1_000_000, 2_000_000], [2_000_000, 3_000_000]],
        "edges_live": [[True, False], [False, False]]}}
    m = repeated_viewing_marks([touch], "c")
    assert list(m) == [(1.0, 3.0)] and m.live == [(True, False)]
