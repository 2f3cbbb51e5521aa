"""The analysis plan: written before any data (``python -m analysis plan STUDY.toml --out
plan.json``), stated by the report with its SHA-256 and every deviation from it (``python -m
analysis report --plan plan.json``). The format is owned here.

**plan.json** (``format = "facestudy.analysis-plan"``, ``schema_version = 1``)::

    created, facestudy (version),
    study {file (name only), study_id, versions, conditions [...], clips (count), practice, phases,
           break_every}   (stimuli.design.overview: no seed, schedule or take; nothing secret),
    participants {planned, rule (how the number was chosen, free text)},
    settings {every field of analysis.results.ReportSettings},
    exclusions [rules, in words], alpha, margin, lags {first_s, repeated_s, sensitivity_s [...]},
    models {primary, glmm, lmm, fallback, singular_tolerance},
    tests [{family, size, members, method}]   (analysis.results.holm_families),
    model_comparison [terms tested by likelihood ratio],
    secondary [analyses reported beside the planned tests],
    perceptual_tests [{type, parameters, analysis, systems, models}]   (the study's [[tests]] in
                      their order: conventions.paradigms; a judged type's systems compared, captured
                      first, and its plugin's section: analysis.judged.paradigms ``plan_section``)

A plan file is never overwritten. Reading one checks its format and every field the comparison
uses; a plan that is not one is refused with the file and the field named.
"""

from __future__ import annotations

import datetime
import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from analysis.judged.paradigms import PLANS, PLUGINS
from analysis.results import ReportSettings, holm_families
from conventions.errors import InputError
from conventions.files import sha256_file, write_json_atomic

PLAN_FORMAT = "facestudy.analysis-plan"
PLAN_VERSION = 1


class PlanError(InputError):
    """An analysis plan that cannot be written (the file exists) or read (not a plan, malformed)."""


@dataclass(frozen=True)
class Plan:
    path: Path
    sha256: str
    doc: dict


def make_plan(study_path, settings: ReportSettings, participants: int, *, rule: str = "") -> dict:
    """The plan document (module docstring) for the study TOML at ``study_path``."""
    from importlib.metadata import PackageNotFoundError, version

    from analysis.models.lmm import SINGULAR_TOL
    from analysis.models.lrt import FIXED_TESTS, SLOPES_TEST
    from analysis.models.mixed import LME4_GLMM, LME4_LMM, PRIMARY_MODEL, random_formula
    from analysis.scoring.table import TABLE_LAGS
    from stimuli.design.overview import read_design

    settings.check()
    if not isinstance(participants, int) or participants < 2:
        raise PlanError(f"planned participants: {participants!r}; at least 2 are needed")
    design = read_design(study_path)
    try:
        facestudy = version("facestudy")
    except PackageNotFoundError:
        facestudy = "unknown"
    s = settings
    exclusions = [
        "a log that is unreadable, forged (hash chain broken), of another build, conflicting with another, or off "
        "the session plan is left out with its reason (analysis.scoring.load); --strict refuses the study instead",
        "sessions recorded without sound are left out" + (" (included: include_silent)" if s.include_silent else ""),
        "practice clips are not scored; a first viewing interrupted or refused by the online server is not scored",
        ("transition zones (crossfades) excluded from P and C" if s.exclude_transitions else
         "transition zones scored"),
        ("catch intervals and the tolerance after them excluded from P and C" if s.exclude_catch else
         "catch intervals scored as captured time"),
        (f"participants who mark fewer than {s.min_catch_hit_rate:g} of the catch intervals are excluded"
         if s.min_catch_hit_rate is not None else "no participant is excluded for missing catch intervals"),
    ]
    return {"format": PLAN_FORMAT, "schema_version": PLAN_VERSION,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), "facestudy": facestudy,
            "study": {"file": Path(study_path).name, "study_id": design.study_id, "versions": design.versions,
                      "conditions": list(design.conditions), "clips": len(design.clips), "practice": design.practice,
                      "phases": list(design.session.phases), "break_every": design.session.break_every},
            "participants": {"planned": participants, "rule": rule},
            "settings": asdict(s), "exclusions": exclusions, "alpha": s.alpha, "margin": s.margin,
            "lags": {"first_s": s.lag_s, "repeated_s": s.lag_repeated_s, "sensitivity_s": list(TABLE_LAGS)},
            "models": {"primary": PRIMARY_MODEL,
                       "glmm": f"{LME4_GLMM} + {random_formula(design.conditions)}, binomial (logit), Laplace",
                       "lmm": f"{LME4_LMM} + {random_formula(design.conditions)}, REML",
                       "fallback": "slopes whose variance is at 0 are dropped; a fit that does not converge is "
                                   "refitted with random intercepts only",
                       "singular_tolerance": SINGULAR_TOL},
            "tests": holm_families(len(design.conditions)),
            "model_comparison": [*FIXED_TESTS, SLOPES_TEST],
            "secondary": ["Wilcoxon signed-rank tests", "cluster bootstraps", "segment d' and c",
                          "the main results at reaction lags " + ", ".join(f"{x:g}" for x in TABLE_LAGS) + " s",
                          "per-item rates", "observer parameters with bootstrap intervals", "power per condition"],
            "perceptual_tests": [test_section(test_type, params, design.conditions)
                                 for test_type, params in design.tests]}


def test_section(test_type: str, params: dict, conditions) -> dict:
    """A perceptual test's section of the plan: its type and parameters, and for a judged type the
    systems it compares (captured motion first) and its plugin's section (the analysis and its
    models, :mod:`analysis.judged.paradigms`)."""
    from types import SimpleNamespace

    from stimuli.paradigms import compared

    if test_type not in PLUGINS:  # the detection test: the plan's other fields
        return {"type": test_type, "parameters": params, "analysis": PLANS[test_type]}
    systems = compared(test_type, SimpleNamespace(**params), tuple(conditions))
    return {"type": test_type, "parameters": params, "systems": systems,
            **PLUGINS[test_type].plan_section(params, systems)}


def write_analysis_plan(doc: dict, out) -> Path:
    """Write ``doc`` to ``out`` (refused if ``out`` exists: a plan is written once)."""
    out = Path(out)
    if out.exists():
        raise PlanError(f"{out}: a file is already there; a plan is written once (choose another --out)")
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, doc)
    return out


def read_analysis_plan(path) -> Plan:
    """The plan at ``path`` with its SHA-256, checked field by field (module docstring)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise PlanError(f"{path}: no such plan file") from None
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise PlanError(f"{path}: not a JSON analysis plan ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        raise PlanError(f"{path}: not an analysis plan (format is not {PLAN_FORMAT!r})")
    if doc.get("schema_version") != PLAN_VERSION:
        raise PlanError(f"{path}: schema_version {doc.get('schema_version')!r}; this version reads {PLAN_VERSION}")
    problems = []
    settings = doc.get("settings")
    names = {f.name for f in fields(ReportSettings)}
    if not isinstance(settings, dict):
        problems.append("settings: missing or not an object")
    else:
        problems += [f"settings.{k}: unknown setting" for k in settings if k not in names]
    study = doc.get("study")
    if not isinstance(study, dict) or not isinstance(study.get("conditions"), list):
        problems.append("study.conditions: missing or not a list")
    planned = (doc.get("participants") or {}).get("planned") if isinstance(doc.get("participants"), dict) else None
    if not isinstance(planned, int) or isinstance(planned, bool) or planned < 2:
        problems.append(f"participants.planned: {planned!r}, not a whole number >= 2")
    if not isinstance(doc.get("tests"), list):
        problems.append("tests: missing or not a list")
    if problems:
        raise PlanError(f"{path}: " + "; ".join(problems))
    return Plan(path, sha256_file(path), doc)


def _same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-12)
    return a == b


def deviations(plan: dict, r) -> list[dict]:
    """Every way the analysis ``r`` (:class:`analysis.results.StudyResults`) departs from the plan:
    [{what, planned, actual, note}], in the plan's order: each setting; for the detection test the
    design (conditions, phases), the number of participants analysed, the test families' sizes,
    and the fitted models where a fallback changed them (noted as the plan's rule); then each
    judged test (:func:`judged_deviations`)."""
    out = _setting_deviations(plan, r)
    if r.detection:
        out += _detection_deviations(plan, r)
    return out + judged_deviations(plan, r)


def _setting_deviations(plan: dict, r) -> list[dict]:
    out = []
    used = asdict(r.settings)
    by_rule = plan.get("settings", {}).get("lag_rule") == "practice-median"  # the lag is the rule's
    for name, planned in plan.get("settings", {}).items():
        if name == "lag_s" and by_rule and used.get("lag_rule") == "practice-median":
            continue
        if name in used and not _same(planned, used[name]):
            out.append({"what": f"setting {name}", "planned": planned, "actual": used[name], "note": ""})
    return out


def _detection_deviations(plan: dict, r) -> list[dict]:
    out = []
    study = plan.get("study", {})
    if list(study.get("conditions", [])) != list(r.key.conditions):
        out.append({"what": "conditions", "planned": study.get("conditions"), "actual": list(r.key.conditions),
                    "note": "the key's conditions differ from the study's"})
    phases = sorted(set(r.scores["phase"]))
    if sorted(study.get("phases", phases)) != phases:
        out.append({"what": "phases", "planned": study.get("phases"), "actual": phases, "note": ""})
    n = int(r.participants["participant"].nunique())
    planned_n = plan.get("participants", {}).get("planned")
    if planned_n is not None and n != planned_n:
        out.append({"what": "participants analysed", "planned": planned_n, "actual": n,
                    "note": f"{len(r.excluded)} excluded by the rule" if r.excluded else ""})
    sizes = {"pooled contrasts": len(r.tests), "conditions": len(r.condition_tests),
             "pairs of conditions": len(r.condition_pairs)}
    for fam in plan.get("tests", []):
        if isinstance(fam, dict) and fam.get("family") in sizes and fam.get("size") != sizes[fam["family"]]:
            out.append({"what": f"test family {fam['family']}", "planned": fam.get("size"),
                        "actual": sizes[fam["family"]], "note": "tests in the family (Holm)"})
    for name, m in (("GLMM", r.glmm), ("LMM", r.mixed)):
        if m is None:
            out.append({"what": f"{name}", "planned": "fitted", "actual": "not fitted", "note": ""})
        elif m.fallback:
            from analysis.models.mixed import random_formula

            actual = m.formula.split(" + ", 1)[1] if " + " in m.formula else m.formula
            actual = actual.removesuffix(", binomial (logit)")
            out.append({"what": f"{name} random part", "planned": random_formula(study.get("conditions", [])),
                        "actual": actual,
                        "note": f"the plan's fallback rule: {m.fallback}"})
    return out


def _plain(value):
    """A value as JSON holds it (tuples as lists), for comparing planned and used parameters."""
    return json.loads(json.dumps(value))


def judged_deviations(plan: dict, r) -> list[dict]:
    """Each planned perceptual test against what the report analysed (its plugin's section of the
    plan): a test not run or of another type, a parameter changed, other systems compared, another
    number of participants than planned, and a planned model not fitted (with the reason its
    notes give); a judged test the plan does not name."""
    out = []
    planned_n = (plan.get("participants") or {}).get("planned")
    tests = [t for t in plan.get("perceptual_tests", []) if isinstance(t, dict)]
    by_index = {res.index: res for res in r.judged}
    for k, t in enumerate(tests):
        test_type, what = t.get("type"), f"test {k + 1} ({t.get('type')})"
        if test_type not in PLUGINS:
            if not r.detection:
                out.append({"what": what, "planned": "run", "actual": "not run", "note": ""})
            continue
        res = by_index.get(k)
        if res is None or res.type != test_type:
            out.append({"what": what, "planned": test_type, "actual": res.type if res else "not in the key",
                        "note": ""})
            continue
        used = _plain(asdict(res.params))
        out += [{"what": f"{what} parameter {name}", "planned": value, "actual": used[name], "note": ""}
                for name, value in (t.get("parameters") or {}).items() if name in used and not _same(value, used[name])]
        if "systems" in t and list(t["systems"]) != list(res.conditions):
            out.append({"what": f"{what} systems", "planned": t["systems"], "actual": list(res.conditions),
                        "note": "the key's systems differ from the plan's"})
        n = int(res.responses["participant"].nunique()) if len(res.responses) else 0
        if planned_n is not None and n != planned_n:
            out.append({"what": f"{what} participants analysed", "planned": planned_n, "actual": n, "note": ""})
        not_fitted = dict(x.split(" not fitted: ", 1) for x in res.notes if " not fitted: " in x)
        out += [{"what": f"{what} {model}", "planned": "fitted", "actual": "not fitted", "note": not_fitted[model]}
                for model in t.get("models", []) if model in not_fitted]
    out += [{"what": f"test {res.index + 1} ({res.type})", "planned": "not in the plan", "actual": "run", "note": ""}
            for res in r.judged if res.index >= len(tests)]
    return out
