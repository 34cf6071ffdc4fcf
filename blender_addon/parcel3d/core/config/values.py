"""Value types of recipe keys and preset values: each checks one value and says what is wrong in words.

``check(value)`` returns ``(value, None)`` (normalised: ints stay ints, numbers become floats) or
``(None, problem)``, where the problem reads after the key's name: ``'seed' must be an integer, got "x"``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from ..errors import ConfigError
from ..names import check_component, check_preset_name

@dataclass(frozen=True)
class Int:
    lo: int
    hi: int

    def check(self, v):
        if isinstance(v, bool) or not isinstance(v, int):
            return None, f"must be an integer, got {show_value(v)}"
        if not self.lo <= v <= self.hi:
            return None, f"must be within [{self.lo}, {self.hi}], got {v}"
        return v, None

    def describe(self) -> str:
        return f"integer in [{self.lo}, {self.hi}]"


@dataclass(frozen=True)
class Num:
    lo: float
    hi: float
    lo_open: bool = False

    def check(self, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return None, f"must be a number, got {show_value(v)}"
        if not math.isfinite(v):
            return None, f"must be a finite number, got {v}"
        if v < self.lo or v > self.hi or (self.lo_open and v == self.lo):
            bracket = "(" if self.lo_open else "["
            return None, f"must be within {bracket}{self.lo:g}, {self.hi:g}], got {v:g}"
        return float(v), None

    def describe(self) -> str:
        return f"number in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"


PROB = Num(0.0, 1.0)


@dataclass(frozen=True)
class Bool:
    def check(self, v):
        return (v, None) if isinstance(v, bool) else (None, f"must be true or false, got {show_value(v)}")

    def describe(self) -> str:
        return "true or false"


@dataclass(frozen=True)
class Str:
    kind: str = "text"  # text | component | preset | choice
    choices: tuple = ()

    def check(self, v):
        if not isinstance(v, str):
            return None, f"must be a string, got {show_value(v)}"
        try:
            if self.kind == "component":
                check_component(v, "value")
            elif self.kind == "preset":
                check_preset_ref(v)
        except ConfigError as exc:
            return None, exc.problem
        if self.choices and v not in self.choices:
            return None, f"must be one of {', '.join(self.choices)}, got {v!r}"
        return v, None

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(f"`{c}`" for c in self.choices)
        return {"component": "a name (`[A-Za-z0-9._-]`)", "preset": "a preset name or `user:NAME` (never a path)"
                }.get(self.kind, "text")


@dataclass(frozen=True)
class Range:
    """``[low, high]`` with ``lo <= low <= high <= hi``."""

    item: Int | Num

    def check(self, v):
        if not isinstance(v, list) or len(v) != 2:
            return None, f"must be [low, high], got {show_value(v)}"
        out = []
        for x in v:
            x, err = self.item.check(x)
            if err:
                return None, err
            out.append(x)
        if out[0] > out[1]:
            return None, f"must have low <= high, got {show_value(v)}"
        return out, None

    def describe(self) -> str:
        return f"[low, high], low <= high, each an {self.item.describe()}".replace("an number", "a number")


@dataclass(frozen=True)
class StrList:
    kind: str = "text"  # text | path | preset
    choices: tuple = ()

    def check(self, v):
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            return None, f"must be a list of strings, got {show_value(v)}"
        for x in v:
            if self.choices and x not in self.choices:
                return None, f"may only name {', '.join(self.choices)}, got {x!r}"
            if self.kind == "preset":
                try:
                    check_preset_ref(x)
                except ConfigError as exc:
                    return None, exc.problem
            if self.kind == "path" and not x.strip():
                return None, "must not contain empty paths"
        if len(set(v)) != len(v):
            return None, f"names an entry twice: {show_value(v)}"
        return list(v), None

    def describe(self) -> str:
        if self.choices:
            return "a list of " + ", ".join(f"`{c}`" for c in self.choices)
        return {"path": "a list of paths", "preset": "a list of preset names"}.get(self.kind, "a list of names")


def show_value(v) -> str:
    try:
        text = json.dumps(v)
    except (TypeError, ValueError):
        text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def check_preset_ref(value: str) -> str:
    """A preset as a manifest names it: a shipped name or ``user:NAME`` (never a path)."""
    name = value[len("user:"):] if value.startswith("user:") else value
    check_preset_name(name, "preset")
    return value


@dataclass(frozen=True)
class Weights:
    """``{preset: weight}``: named presets (shipped or ``user:NAME``) with weights >= 0 that add up
    to 1; ``{}`` names none. Stored in a recipe as sorted ``(name, weight)`` pairs (hashable)."""

    def check(self, v):
        if isinstance(v, tuple):  # the recipe's own stored form
            v = dict(v)
        if not isinstance(v, dict):
            return None, f"must be an object {{preset: weight}}, got {show_value(v)}"
        out = {}
        for name, w in v.items():
            try:
                check_preset_ref(name)
            except ConfigError as exc:
                return None, f"names {name!r}: {exc.problem}"
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
                return None, f"weight of {name!r} must be a number >= 0, got {show_value(w)}"
            out[name] = float(w)
        if out and abs(sum(out.values()) - 1.0) > 1e-6:
            return None, f"weights must add up to 1, got {sum(out.values()):g}"
        return dict(sorted(out.items())), None

    def describe(self) -> str:
        return "an object {preset: weight}, weights >= 0 adding up to 1"
