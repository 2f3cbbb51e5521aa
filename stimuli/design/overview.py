"""The study's design as an analysis plan needs it, read from the study TOML (the format
:mod:`stimuli.design.study` owns and checks in full) without opening any file it names and without the
model or the rig: the study id, versions, conditions, clips, practice, session settings and
the perceptual tests with their parameters.

Nothing secret is read into it: the seed (from which every schedule derives), the takes and the
clip boundaries stay out, so a plan written from it can be published before the study runs.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

from conventions.errors import InputError
from conventions.paradigms import parse_tests
from conventions.settings import from_table
from stimuli.bundle.manifest import DEFAULT_CONDITION, SessionSettings


class DesignError(InputError):
    """A study TOML whose design cannot be read (not TOML, or its design keys malformed)."""


@dataclass(frozen=True)
class StudyDesign:
    study_id: str
    versions: int  # versions per clip (participant groups)
    conditions: tuple[str, ...]  # the systems compared, in the study's order
    clips: tuple[str, ...]  # the experimenter's clip names (not shown to participants)
    practice: bool
    session: SessionSettings
    tests: tuple[tuple[str, dict], ...] = (("detection", {}),)  # the [[tests]] in order: (type, parameters)


def read_design(path) -> StudyDesign:
    """The design of the study TOML at ``path`` (module docstring); raises :class:`DesignError`."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DesignError(f"{path}: file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DesignError(f"{path}: not valid TOML: {exc}") from None
    problems = []
    study_id = doc.get("study_id")
    if not isinstance(study_id, str) or not study_id:
        problems.append("study_id: missing or not a string")
    versions = doc.get("versions", 2)
    if not isinstance(versions, int) or isinstance(versions, bool) or versions < 1:
        problems.append(f"versions: must be a whole number >= 1, not {versions!r}")
    conditions = doc.get("conditions") or {DEFAULT_CONDITION: {}}
    if not isinstance(conditions, dict):
        problems.append("conditions: must be a table of [conditions.NAME] tables")
        conditions = {}
    clips = doc.get("clips", [])
    if not isinstance(clips, list) or not all(isinstance(c, dict) for c in clips):
        problems.append("clips: must be an array of [[clips]] tables")
        clips = []
    session, found = from_table(SessionSettings, doc.get("session", {}), "session")
    problems += found
    tests, found = parse_tests(doc.get("tests"))
    problems += found
    if problems:
        raise DesignError(f"{path}: " + "; ".join(problems))
    return StudyDesign(study_id, versions, tuple(conditions), tuple(str(c.get("name", f"clip {k + 1}"))
                                                                   for k, c in enumerate(clips)),
                       isinstance(doc.get("practice"), dict), session,
                       tuple((kind, asdict(params)) for kind, params in tests))
