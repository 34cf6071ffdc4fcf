"""Cardboard presets -> seeded shader parameters -> the node group's input values.

A cardboard preset (``presets/cardboard/*.json``) gives a range ``[low, high]`` per look
parameter; a texture of the set draws one value from each, seeded by (set seed, index), so a
texture set is reproducible one texture at a time (and so in any order, by any worker).
"""

from __future__ import annotations

import colorsys

import numpy as np




def check_preset(preset: dict, source=None) -> dict:
    """Every value within its limits (:data:`preset_limits.CARDBOARD`)."""
    from ..config.preset_limits import check

    return check("cardboard", preset, source or preset.get("_name"))


def _draw(rng: np.random.Generator, low_high) -> float:
    lo, hi = low_high
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def _hsv(rng, preset: dict, prefix: str) -> list[float]:
    h, s, v = (_draw(rng, preset[f"{prefix}_{part}"]) for part in ("hue", "saturation", "value"))
    return [round(c, 6) for c in colorsys.hsv_to_rgb(h, s, v)]


def sample_parameters(presets: list[dict], seed: int, index: int) -> dict:
    """The look of texture ``index`` of the set: a preset chosen by weight, then a value per range.

    Colours are display (sRGB) values; :func:`node_inputs` converts them for the shader.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    weights = np.array([p["weight"] for p in presets], float)
    preset = presets[int(rng.choice(len(presets), p=weights / weights.sum()))]
    tape = rng.uniform() < preset["tape_p"]
    params = {
        "preset": preset["_name"],
        "tile_m": float(preset["tile_m"]),
        "base_tint": _hsv(rng, preset, "tint"),
        "fibre_noise": _draw(rng, preset["fibre_noise"]),
        "flute_direction_deg": _draw(rng, preset["flute_direction_deg"]),
        "flute_spacing_mm": _draw(rng, preset["flute_spacing_mm"]),
        "flute_depth": _draw(rng, preset["flute_depth"]),
        "print_fade": _draw(rng, preset["print_fade"]),
        "tape": 0.0,
        "tape_width_mm": _draw(rng, preset["tape_width_mm"]),
        "tape_offset_m": _draw(rng, preset["tape_offset_m"]),
        "tape_colour": _hsv(rng, preset, "tape"),
        "dirt": _draw(rng, preset["dirt"]),
        "scuffs": _draw(rng, preset["scuffs"]),
        "roughness": _draw(rng, preset["roughness"]),
        "bump_strength": _draw(rng, preset["bump_strength"]),
        "noise_seed": float(rng.integers(0, 1000)),
    }
    if tape:
        params["tape"] = round(float(rng.uniform(0.7, 1.0)), 6)
    return {k: round(v, 6) if isinstance(v, float) else v for k, v in params.items()}


def srgb_to_linear(c: float) -> float:
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def node_inputs(params: dict) -> dict:
    """``{group input name: value}`` for the ``Parcel3D Cardboard`` node group."""
    lin = lambda rgb: [srgb_to_linear(c) for c in rgb] + [1.0]
    return {
        "Base Tint": lin(params["base_tint"]),
        "Fibre Noise": params["fibre_noise"],
        "Flute Direction": float(np.radians(params["flute_direction_deg"])),
        "Flute Spacing": params["flute_spacing_mm"] / 1000.0,
        "Flute Depth": params["flute_depth"],
        "Print Fade": params["print_fade"],
        "Tape": params["tape"],
        "Tape Width": params["tape_width_mm"] / 1000.0,
        "Tape Offset": params["tape_offset_m"] + params["tile_m"] / 2,
        "Tape Colour": lin(params["tape_colour"]),
        "Dirt": params["dirt"],
        "Scuffs": params["scuffs"],
        "Roughness": params["roughness"],
        "Bump Strength": params["bump_strength"],
        "Seed": params["noise_seed"],
    }
