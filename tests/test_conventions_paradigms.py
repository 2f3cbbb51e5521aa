"""The test types' declarations (conventions.paradigms): a study's [[tests]] checked with the rest
of the study file (every bad value listed with its place), each trial record checked on its own,
and the A/B plan's counterbalancing as property tests."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conventions.paradigms import ab, parse_tests, record_problems

ROOT = Path(__file__).resolve().parents[1]


def test_tests_default_to_the_detection_test_alone():
    tests, problems = parse_tests(None)
    assert [k for k, _ in tests] == ["detection"] and problems == []


def test_every_bad_parameter_is_listed_with_its_place():
    tests, problems = parse_tests([
        {"type": "ab", "question": "Which lips match the speech better?", "layout": "sideways", "max_plays": 0},
        {"type": "rating", "scale": "stars"},
        {"type": "mushra", "reference_min": 120, "exclude_flagged": "yes"},
        {"type": "real_or_generated", "confidence": True, "colour": "red"},
        {"type": "mos"},
        "ab",
    ])
    assert problems == [
        "tests[1].layout = 'sideways': must be one of 'side_by_side', 'sequential'",
        "tests[1].max_plays = 0: must be a whole number (plays of each rendering, the first included) in [1, 10]",
        "tests[2].scale = 'stars': must be one of 'acr5', 'slider'",
        "tests[3].reference_min = 120: must be a number (score) in [0, 100]",
        "tests[3].exclude_flagged = 'yes': must be true or false",
        "tests[4].colour: unknown key (known: question, confidence, max_plays)",
        "tests[5].type = 'mos': must be one of 'detection', 'ab', 'rating', 'mushra', 'real_or_generated', 'ccr'",
        "tests[6]: must be a table with a type, not 'ab'",
    ]
    assert tests[0][1].question == "Which lips match the speech better?"
    assert parse_tests([{"type": "detection"}, {"type": "detection"}])[1] == [
        "tests: the detection test can run once per session"]


def _study(tmp_path, tests: str) -> Path:
    text = (ROOT / "examples" / "demo-study.toml").read_text()
    path = tmp_path / "study.toml"
    path.write_text(text + "\n" + tests)
    (tmp_path / "tracks").mkdir(exist_ok=True)
    return path


def test_a_study_file_names_its_tests_and_their_conditions_are_checked(tmp_path, data_dir):
    from stimuli.design.study import StudyError, load_study

    good = _study(tmp_path, '[[tests]]\ntype = "detection"\n[[tests]]\ntype = "ab"\nno_preference = true\n'
                            '[[tests]]\ntype = "rating"\n')
    study = load_study(good, data_dir=data_dir)
    assert [k for k, _ in study.tests] == ["detection", "ab", "rating"] and study.tests[1][1].no_preference
    bad = _study(tmp_path, '[[tests]]\ntype = "ab"\nconditions = ["model", "theirs"]\n'
                           '[[tests]]\ntype = "mushra"\nanchor = "nobody"\n')
    with pytest.raises(StudyError) as err:
        load_study(bad, data_dir=data_dir)
    text = str(err.value)
    assert "tests[1].conditions: 'theirs' not among the study's conditions (model, control)" in text
    assert "tests[2].anchor = 'nobody': not among the study's conditions" in text


@pytest.mark.parametrize("kind,data,expected", [
    ("ab", {"test": 0, "trial": 1, "stimulus_a": "s1", "stimulus_b": "s1", "choice": "left", "rt_ms": float("nan"),
            "plays": 1, "x": 1},
     ["unknown field(s) 'x' (known: choice, plays, rt_ms, stimulus_a, stimulus_b, test, trial)",
      "stimulus_a and stimulus_b are the same clip", "choice = 'left': must be one of 'a', 'b', 'none'",
      "rt_ms = nan: must be a response time in milliseconds in [0, 3600000]"]),
    ("rating", {"test": 16, "trial": -1, "stimulus": "../etc", "score": 6, "rt_ms": 10, "plays": 0},
     ["test = 16: must be the test's place in the session's tests, 0 to 15",
      "trial = -1: must be a whole number in [0, 100000)",
      "stimulus = '../etc': must be a stimulus id (letters, digits, - and _)",
      "plays = 0: must be the number of times the clip was played, 1 to 100"]),
    ("mushra", {"test": 3, "trial": 0, "stimuli": ["a", "a"], "scores": [10], "rt_ms": 1e12},
     ["stimuli: a clip is listed twice", "scores: must be a list of one score per stimulus",
      "rt_ms = 1000000000000.0: must be a response time in milliseconds in [0, 3600000]"]),
    ("real_or_generated", {"test": 2, "trial": 0, "stimulus": "s", "answer": "real", "rt_ms": 5, "plays": 1,
                           "confidence": 9},
     ["answer = 'real': must be one of 'captured', 'generated'", "confidence = 9: must be a whole number in [1, 5]"]),
    ("ab", {"test": 1, "trial": 3, "stimulus_a": "s1", "stimulus_b": "s2", "choice": "none", "rt_ms": 812.5,
            "plays": 2}, []),
])
def test_each_trial_record_is_checked_on_its_own(kind, data, expected):
    assert record_problems(kind, data) == expected
    assert record_problems(kind, [1, 2]) == ["data must be an object, not [1, 2]"]


def test_an_acr_score_must_be_a_whole_category():
    from conventions.paradigms import rating

    ok = {"test": 0, "trial": 0, "stimulus": "s", "rt_ms": 1, "plays": 1}
    acr, slider = rating.Params(scale="acr5"), rating.Params(scale="slider")
    assert rating.record_problems({**ok, "score": 4}, acr) == []
    assert rating.record_problems({**ok, "score": 3.5}, acr) == ["score = 3.5: must be a whole number in [1, 5]"]
    assert rating.record_problems({**ok, "score": 63.2}, slider) == []
    assert rating.record_problems({**ok, "score": 4, "plays": 3}, acr) == ["plays = 3: the test allows at most 2"]


def test_a_record_is_checked_against_its_tests_parameters():
    from conventions.paradigms import ab, real_or_generated

    choice = {"test": 0, "trial": 0, "stimulus_a": "s1", "stimulus_b": "s2", "choice": "none", "rt_ms": 900, "plays": 1}
    assert ab.record_problems(choice, ab.Params(no_preference=True)) == []
    assert ab.record_problems(choice, ab.Params()) == ["choice = 'none': the test does not offer no preference"]
    judged = {"test": 0, "trial": 0, "stimulus": "s1", "answer": "generated", "rt_ms": 900, "plays": 1}
    assert real_or_generated.record_problems({**judged, "confidence": 4}, real_or_generated.Params()) == [
        "confidence: given, but the test does not ask for it"]
    assert real_or_generated.record_problems(judged, real_or_generated.Params(confidence=True)) == [
        "confidence: missing (the test asks for it)"]


@settings(max_examples=60, deadline=None)
@given(k=st.integers(2, 5), n_items=st.integers(1, 5), blocks=st.integers(1, 4), seed=st.integers(0, 10**6))
def test_ab_plan_balances_pairs_sides_and_orders(k, n_items, blocks, seed):
    """Over any even number of participants: every (item, pair) shown equally often each way round,
    so each condition equally often left/first and right/second; each participant sees every pair
    on every item once, in a shuffled order reproducible from the seed."""
    conditions = [f"c{i}" for i in range(k)]
    items = [f"i{j}" for j in range(n_items)]
    n_pairs = k * (k - 1) // 2
    left, right, oriented = Counter(), Counter(), Counter()
    for p in range(2 * blocks):
        trials = ab.trials(conditions, items, p, seed)
        assert trials == ab.trials(conditions, items, p, seed)
        assert [t.index for t in trials] == list(range(n_items * n_pairs))
        assert Counter((t.item, frozenset((t.a, t.b))) for t in trials) == Counter(
            {(i, frozenset(pair)): 1 for i in items for pair in itertools.combinations(conditions, 2)})
        for t in trials:
            left[t.a] += 1
            right[t.b] += 1
            oriented[(t.item, t.a, t.b)] += 1
    per_side = 2 * blocks * n_items * (k - 1) / 2
    assert all(left[c] == right[c] == per_side for c in conditions)
    for i in items:
        for x, y in itertools.combinations(conditions, 2):
            assert oriented[(i, x, y)] == oriented[(i, y, x)] == blocks


def test_ab_orders_differ_between_participants_and_bad_plans_are_refused():
    orders = {tuple((t.item, t.a, t.b) for t in ab.trials(["x", "y", "z"], ["i1", "i2"], p, 7)) for p in range(6)}
    assert len(orders) > 1
    with pytest.raises(ValueError, match="two or more distinct conditions"):
        ab.trials(["x"], ["i1"], 0, 7)
    with pytest.raises(ValueError, match="at least one item"):
        ab.trials(["x", "y"], [], 0, 7)
