"""MUSHRA on the build's side (:mod:`conventions.paradigms.mushra`): every system's whole-clip
rendering of every item (captured motion among them: the hidden reference); the bundle record
names each item's captured rendering, shown as the labelled reference. The anchor must be one of
the study's conditions."""

from conventions.paradigms import mushra as _spec

NAME = _spec.NAME
PAIRED = False
REFERENCE = True


def layout(params) -> str:
    return ""


def with_captured(params) -> bool:
    return True


def study_problems(params, conditions: list[str], place: str) -> list[str]:
    if params.anchor and params.anchor not in conditions:
        return [f"{place}.anchor = {params.anchor!r}: not among the study's conditions ({', '.join(conditions)}); "
                "\"\" for no anchor"]
    return []
