"""The paper's test: participants mark what feels unnatural while a clip plays (first viewing) and
correct their marks on a second viewing (repeated viewing); scored by eqs. 7-8 (``analysis``).
Its records are the session log's own (``mark_press``, ``mark_release``, ``intervals_final``:
:mod:`study_app.protocol.log`); its settings are the study's ``[session]`` and ``[schedule]`` tables."""

from __future__ import annotations

from dataclasses import dataclass

NAME = "detection"
RECORD = "intervals_final"
SHOWN = ()


@dataclass(frozen=True)
class Params:
    """No parameters of its own: ``[session]`` (phases, breaks, key) and ``[schedule]`` set it."""


def params_problems(params: Params) -> list[str]:
    return []


def record_problems(data, params=None) -> list[str]:
    return []  # checked by the session log's reader (study_app.protocol.log) and analysis.scoring.load
