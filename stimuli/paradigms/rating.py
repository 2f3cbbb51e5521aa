"""Ratings (ACR) on the build's side (:mod:`conventions.paradigms.rating`): every compared
system's whole-clip rendering of every item."""

from conventions.paradigms import rating as _spec

NAME = _spec.NAME
PAIRED = False
REFERENCE = False


def layout(params) -> str:
    return ""


def with_captured(params) -> bool:
    return params.include_captured


def study_problems(params, conditions: list[str], place: str) -> list[str]:
    return []
