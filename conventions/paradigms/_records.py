"""Checks shared by the test types' trial records (each field on its own)."""

from __future__ import annotations

import math
import re

from ..settings import show

ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
MAX_RT_MS = 3_600_000  # an hour: a response time beyond it is not a response time


def trial(data, out: list[str]) -> None:
    v = data.get("trial")
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < 100_000:
        out.append(f"trial = {show(v)}: must be a whole number in [0, 100000)")


def test(data, out: list[str]) -> None:
    v = data.get("test")
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < 16:
        out.append(f"test = {show(v)}: must be the test's place in the session's tests, 0 to 15")


def stimulus(data, key: str, out: list[str]) -> None:
    v = data.get(key)
    if not isinstance(v, str) or not ID.fullmatch(v):
        out.append(f"{key} = {show(v)}: must be a stimulus id (letters, digits, - and _)")


def pair(data, out: list[str]) -> None:
    """A paired type's two stimuli: ``stimulus_a`` and ``stimulus_b``, two distinct clips."""
    stimulus(data, "stimulus_a", out)
    stimulus(data, "stimulus_b", out)
    if data.get("stimulus_a") is not None and data.get("stimulus_a") == data.get("stimulus_b"):
        out.append("stimulus_a and stimulus_b are the same clip")


def rt_ms(data, out: list[str]) -> None:
    v = data.get("rt_ms")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= MAX_RT_MS:
        out.append(f"rt_ms = {show(v)}: must be a response time in milliseconds in [0, {MAX_RT_MS}]")


def plays(data, out: list[str]) -> None:
    v = data.get("plays")
    if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 100:
        out.append(f"plays = {show(v)}: must be the number of times the clip was played, 1 to 100")


def max_plays(data, limit: int, out: list[str]) -> None:
    v = data.get("plays")
    if isinstance(v, int) and not isinstance(v, bool) and v > limit:
        out.append(f"plays = {v}: the test allows at most {limit}")


def number(data, key: str, lo: float, hi: float, out: list[str], *, whole: bool = False) -> None:
    v = data.get(key)
    ok = (not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi
          and (not whole or float(v).is_integer()))
    if not ok:
        out.append(f"{key} = {show(v)}: must be {'a whole number' if whole else 'a number'} in [{lo:g}, {hi:g}]")


def unknown(data, known: set[str], out: list[str]) -> None:
    extra = sorted(set(data) - known)
    if extra:
        out.append(f"unknown field(s) {', '.join(map(repr, extra))} (known: {', '.join(sorted(known))})")
