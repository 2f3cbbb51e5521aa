"""A/B on the build's side (:mod:`conventions.paradigms.ab`): both orders of every pair of the
compared systems on every item, each pair composed into one video in the test's ``layout``."""

from conventions.paradigms import ab as _spec

NAME = _spec.NAME
PAIRED = True
REFERENCE = False


def layout(params) -> str:
    return params.layout


def with_captured(params) -> bool:
    return params.include_captured


def study_problems(params, conditions: list[str], place: str) -> list[str]:
    return []
