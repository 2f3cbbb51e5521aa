"""CCR on the build's side (:mod:`conventions.paradigms.ccr`): both orders of every pair of the
compared systems on every item, each pair composed into one video, the first then the second."""

from conventions.paradigms import ccr as _spec

NAME = _spec.NAME
PAIRED = True
REFERENCE = False


def layout(params) -> str:
    return "sequential"  # P.800 Annex E: the second is judged against the first


def with_captured(params) -> bool:
    return params.include_captured


def study_problems(params, conditions: list[str], place: str) -> list[str]:
    return []
