"""Session planning: groups, the seeded clip order, and the resume rule after a crash."""

from __future__ import annotations

from collections import Counter

from study_app.protocol.log import SessionLog, read_log
from study_app.protocol.session import Step, clip_order, default_group, plan_session

CLIPS = ["s01", "s02", "s03", "s04"]


def test_default_groups_cycle_through_all_groups():
    groups = [default_group(f"P{n:03d}", 3) for n in range(1, 13)]
    assert groups[:4] == [1, 2, 3, 1] and Counter(groups) == {1: 4, 2: 4, 3: 4}


def test_order_is_a_seeded_permutation_per_participant():
    a, seed_a = clip_order(CLIPS, "set", "P001")
    again, seed_again = clip_order(CLIPS, "set", "P001")
    assert (a, seed_a) == (again, seed_again) and sorted(a) == CLIPS
    orders = {tuple(clip_order(CLIPS, "set", f"P{n:03d}")[0]) for n in range(1, 40)}
    assert len(orders) > 10  # participants get different orders
    firsts = Counter(clip_order(CLIPS, "set", f"P{n:03d}")[0][0] for n in range(1, 401))
    assert min(firsts.values()) > 60  # each clip comes first for about a quarter of them


def _log(tmp_path, events):
    log = SessionLog.create(tmp_path, "P007", 1, "set")
    for event, clip, phase in events:
        data = {"intervals_us": []} if event == "intervals_final" else {}
        log.write(event, clip=clip, phase=phase, media_time_us=0 if clip else None, **data)
    log.close()
    return read_log(log.path)


def test_a_fresh_session_does_everything_in_order():
    plan = plan_session(["s02", "s01"], ("first", "repeated"))
    assert plan.steps == (Step("first", "s02"), Step("repeated", "s02"), Step("first", "s01"),
                          Step("repeated", "s01"))
    assert plan.completed == () and plan.interrupted == ()


def test_resume_continues_after_completed_clips_and_never_replays_an_interrupted_first_viewing(tmp_path):
    order = ["s03", "s01", "s04"]
    crashed = _log(tmp_path, [
        ("session_start", None, None),
        ("clip_start", "s03", "first"), ("mark_press", "s03", "first"), ("mark_release", "s03", "first"),
        ("clip_end", "s03", "first"), ("clip_start", "s03", "repeated"), ("intervals_final", "s03", "repeated"),
        ("clip_start", "s01", "first"), ("mark_press", "s01", "first"),  # killed here
    ])
    plan = plan_session(order, ("first", "repeated"), [crashed])
    assert plan.completed == ("s03",) and plan.interrupted == ("s01",)
    assert plan.steps == (Step("repeated", "s01"), Step("first", "s04"), Step("repeated", "s04"))
    assert plan.resumes == (str(crashed.path),)
    # the resumed session records the interruption and finishes s01's repeated viewing
    resumed = _log(tmp_path, [("session_start", None, None), ("clip_interrupted", "s01", "first"),
                              ("clip_start", "s01", "repeated"), ("intervals_final", "s01", "repeated")])
    plan = plan_session(order, ("first", "repeated"), [crashed, resumed])
    assert plan.completed == ("s03", "s01") and plan.steps == (Step("first", "s04"), Step("repeated", "s04"))


def test_first_viewing_only_sessions(tmp_path):
    log = _log(tmp_path, [("clip_start", "s01", "first"), ("clip_end", "s01", "first"),
                          ("clip_start", "s02", "first")])
    plan = plan_session(["s01", "s02", "s03"], ("first",), [log])
    assert plan.steps == (Step("first", "s03"),) and plan.interrupted == ("s02",)
