"""Settings dataclasses checked against their own declarations: one generic checker for every
table of a study file and every setting of a manifest.

A settings dataclass declares each field's type in its annotation and its range in the field's
metadata, made with :func:`setting`::

    @dataclass(frozen=True)
    class RenderSettings:
        width: int = setting(1280, ge=16, le=7680, even=True, unit="pixels")
        fps: float = setting(30.0, gt=0, le=240, unit="frames/s")

Rules: ``ge`` / ``gt`` / ``le`` / ``lt`` (numbers), ``choices`` (the value, or each item of a
tuple), ``choices_text`` (how a message lists the choices), ``max_len`` (characters of text, items of a
tuple), ``min_len`` (items of a tuple),
``pattern`` (a regular expression text must match), ``even`` (whole numbers), ``unique`` (tuple
items), ``unit`` (said in messages). Supported types: ``int``, ``float`` (a whole number is
accepted; NaN and infinities are not), ``bool``, ``str``, ``X | None``, ``tuple[X, ...]`` and
fixed-length ``tuple[X, Y]``; a TOML array or JSON list becomes a tuple.

:func:`from_table` builds an instance from a TOML table or JSON object and lists every problem,
each naming its table and key (``render.fps = 'thirty': must be a number (frames/s) in (0, 240]``);
:func:`problems` checks an existing instance the same way. Why not pydantic or msgspec: the
settings are already frozen dataclasses (their one definition, defaults included), and the
manifest's settings must be checked by ``stimuli.bundle.manifest``, which uses the standard library only
so that a lab machine needs nothing more to verify a bundle; a hundred lines over
``dataclasses.fields`` cover the types the settings use.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Mapping

_MISSING = dataclasses.MISSING


def setting(default, **rules):
    """A dataclass field with a default and the rules of the module docstring."""
    if isinstance(default, list):
        default = tuple(default)
    return dataclasses.field(default=default, metadata={"rules": rules})


def show(value, limit: int = 60) -> str:
    """``repr(value)``, shortened for messages (a 300 MB text must not become a 300 MB message)."""
    r = repr(value)
    if len(r) <= limit:
        return r
    size = f"{len(value):,} characters" if isinstance(value, str) else f"{len(r):,} characters as text"
    return f"{r[:limit]}... ({size})"


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is int:
        return "a whole number"
    if tp is float:
        return "a number"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "text"
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        return f"a list of {len(args)} {_plural(args[0])}"
    if _optional(tp) is not None:
        return _type_name(_optional(tp))
    return getattr(tp, "__name__", str(tp))


def _plural(tp) -> str:
    return {int: "whole numbers", float: "numbers", str: "texts", bool: "true/false values"}.get(tp, "values")


def _optional(tp):
    """X for ``X | None``, else None."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0]
    return None


def _convert(value, tp):
    """(converted value, None) or (None, what it must be)."""
    inner = _optional(tp)
    if inner is not None:
        return (None, None) if value is None else _convert(value, inner)
    if tp is bool:
        return (value, None) if isinstance(value, bool) else (None, _type_name(tp))
    if tp is int:
        return (value, None) if isinstance(value, int) and not isinstance(value, bool) else (None, _type_name(tp))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return None, "a finite number"
        return float(value), None
    if tp is str:
        return (value, None) if isinstance(value, str) else (None, _type_name(tp))
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            return None, _type_name(tp)
        item_types = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
        if len(item_types) != len(value):
            return None, _type_name(tp)
        out = []
        for v, t in zip(value, item_types, strict=True):
            c, why = _convert(v, t)
            if why is not None:
                return None, _type_name(tp)
            out.append(c)
        return tuple(out), None
    return value, None


def _range_text(rules: dict) -> str:
    lo = ("[", rules["ge"]) if "ge" in rules else ("(", rules["gt"]) if "gt" in rules else None
    hi = (rules["le"], "]") if "le" in rules else (rules["lt"], ")") if "lt" in rules else None
    if lo and hi:
        return f" in {lo[0]}{lo[1]:g}, {hi[0]:g}{hi[1]}"
    if lo:
        return f" {'>=' if lo[0] == '[' else '>'} {lo[1]:g}"
    if hi:
        return f" {'<=' if hi[1] == ']' else '<'} {hi[0]:g}"
    return ""


def _broken(value, rules: dict) -> bool:
    """Whether a value of the right type breaks its rules."""
    if value is None:
        return False
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if ("ge" in rules and value < rules["ge"]) or ("gt" in rules and value <= rules["gt"]) or \
                ("le" in rules and value > rules["le"]) or ("lt" in rules and value >= rules["lt"]):
            return True
        if rules.get("even") and value % 2:
            return True
    items = value if isinstance(value, tuple) else (value,)
    if "choices" in rules and any(v not in rules["choices"] for v in items):
        return True
    if isinstance(value, (str, tuple)):
        if "max_len" in rules and len(value) > rules["max_len"]:
            return True
        if "min_len" in rules and len(value) < rules["min_len"]:
            return True
    if isinstance(value, str) and "pattern" in rules and not re.fullmatch(rules["pattern"], value):
        return True
    return bool(isinstance(value, tuple) and rules.get("unique") and len(set(value)) != len(value))


def _expectation(tp, rules: dict) -> str:
    unit = f" ({rules['unit']})" if rules.get("unit") else ""
    inner = _optional(tp) or tp
    choices = ", ".join(map(repr, rules.get("choices", ())))
    if "choices" in rules and typing.get_origin(inner) is tuple:
        text = f"a list of {choices}" + (" (each at most once)" if rules.get("unique") else "")
        if rules.get("min_len"):
            text += ", not empty"
        return text
    if "choices" in rules:
        return f"one of {rules.get('choices_text', choices)}"
    text = _type_name(inner) + unit + _range_text(rules)
    if rules.get("even"):
        text += ", even"
    if "max_len" in rules and inner is str:
        text += f", at most {rules['max_len']:,} characters"
    elif "max_len" in rules or "min_len" in rules:
        text += f" ({rules.get('min_len', 0)} to {rules.get('max_len', 'any number of')} items)"
    if "pattern" in rules:
        text += f" matching {rules.get('pattern_text', rules['pattern'])}"
    return text


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def check_value(cls, name: str, value, where: str) -> tuple[object, str | None]:
    """(value converted to the field's type, None) or (None, a problem naming ``where.name``)."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    tp, rules = _hints(cls)[name], dict(f.metadata.get("rules", {}))
    converted, why = _convert(value, tp)
    if why is not None or _broken(converted, rules):
        return None, f"{where}.{name} = {show(value)}: must be {_expectation(tp, rules)}"
    return converted, None


def from_table(cls, table, where: str, base=None):
    """(instance, problems): ``cls`` built from ``table`` (a TOML table / JSON object) on top of
    ``base`` (default: the defaults); a key with a problem keeps the base's value."""
    if not isinstance(table, Mapping):
        return (base if base is not None else cls()), [f"{where}: must be a table of settings, not {show(table)}"]
    names = [f.name for f in dataclasses.fields(cls)]
    problems, values = [], {}
    for key, value in table.items():
        if key not in names:
            problems.append(f"{where}.{key}: unknown key (known: {', '.join(names)})")
            continue
        converted, why = check_value(cls, key, value, where)
        if why is not None:
            problems.append(why)
        else:
            values[key] = converted
    start = base if base is not None else cls()
    return dataclasses.replace(start, **values), problems


def problems(obj, where: str) -> list[str]:
    """Every field of an existing settings instance that breaks its type or rules."""
    out = []
    for f in dataclasses.fields(obj):
        _, why = check_value(type(obj), f.name, getattr(obj, f.name), where)
        if why is not None:
            out.append(why)
    return out
