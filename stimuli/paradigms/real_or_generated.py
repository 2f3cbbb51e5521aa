"""Real or generated on the build's side (:mod:`conventions.paradigms.real_or_generated`): the
whole-clip renderings of every condition and of captured motion (always: it is the "real" one)."""

from conventions.paradigms import real_or_generated as _spec

NAME = _spec.NAME
PAIRED = False
REFERENCE = False


def layout(params) -> str:
    return ""


def with_captured(params) -> bool:
    return True


def study_problems(params, conditions: list[str], place: str) -> list[str]:
    return []
