"""Types and ranges of every preset value: one table, used by the preset loader (farm and GUI)
and by the add-on's panels for their min/max, so a preset can hold nothing a panel could not.
"""

from __future__ import annotations

from .values import PROB, Bool, Int, Num, Range, Str, StrList

_POS = Num(0.0, 1e6, lo_open=True)

_FACE_CHOICES = ("any", "largest", "+x", "-x", "+y", "-y", "+z", "-z")
DAMAGE = {
    "mechanism": Str("text", ("drop", "crush", "impact", "sequence", "surface")),
    "template.cells_longest": Int(2, 80),
    "drop.orientation": Str("text", ("corner", "edge", "face", "any")),
    "drop.height_m": Range(Num(0.05, 10.0)),
    "drop.tilt_jitter_deg": Num(0.0, 90.0),
    "drop.frames": Int(10, 500),
    "material.mass": Range(Num(0.001, 1.0)),
    "material.pressure_factor": Range(Num(0.0, 5.0)),
    "material.bending_stiffness": Range(Num(0.0, 100.0)),
    "material.flat_stiffening": Num(0.0, 3.0),
    "material.stiffness": Range(Num(0.1, 100.0)),
    "material.quality": Int(1, 50),
    "material.ground_friction": Num(0.0, 100.0),
    "crush.face": Str("text", _FACE_CHOICES),
    "crush.load": Str("text", ("plate", "weight")),
    "crush.footprint": Range(Num(0.1, 1.0)),
    "crush.compression": Range(Num(0.01, 0.6)),
    "crush.approach_frames": Int(2, 400),
    "crush.frames": Int(10, 500),
    "impact.face": Str("text", _FACE_CHOICES),
    "impact.tool": Str("text", ("rod", "tine", "corner")),
    "impact.size_rel": Range(Num(0.005, 0.25)),
    "impact.depth_rel": Range(Num(0.01, 0.6)),
    "impact.approach_frames": Int(2, 400),
    "impact.point_rel": Num(0.0, 0.45),
    "impact.frames": Int(10, 500),
    "impact.volume_min": Num(0.0, 1.0, lo_open=True),
    "impact.volume_max": Num(0.0, 1.0, lo_open=True),
    "impact.puncture_p": PROB,
    "impact.puncture_radius_rel": Range(Num(0.01, 0.5)),
    "sequence.hits": Range(Int(1, 6)),
    "sequence.presets": StrList("preset"),
    "surface.water_p": PROB,
    "surface.scuff_p": PROB,
    "surface.water_radius_rel": Range(Num(0.05, 1.0)),
    "surface.scuffs": Range(Int(1, 8)),
    "surface.torn_label_p": PROB,
    "tracking.inlier_threshold_rel": Num(0.0, 1.0, lo_open=True),
    "tracking.iterations": Int(1, 100_000),
    "tracking.min_inlier_ratio": PROB,
    "smoothing.iterations": Int(0, 20),
    "smoothing.lam": Num(0.0, 1.0),
}

_UNIT = Range(Num(0.0, 1.0))
CARDBOARD = {
    "description": Str(),
    "weight": Num(0.0, 1e6, lo_open=True),
    "tile_m": Num(0.01, 100.0),
    **{k: _UNIT for k in ("tint_hue", "tint_saturation", "tint_value", "fibre_noise", "flute_depth", "print_fade",
                          "tape_hue", "tape_saturation", "tape_value", "dirt", "scuffs", "roughness",
                          "bump_strength")},
    "flute_direction_deg": Range(Num(-180.0, 180.0)),
    "flute_spacing_mm": Range(Num(0.5, 100.0)),
    "tape_p": PROB,
    "tape_width_mm": Range(Num(1.0, 500.0)),
    "tape_offset_m": Range(Num(-10.0, 10.0)),
}

SCENES = {
    "distractors.min": Int(0, 10),
    "distractors.max": Int(0, 10),
    "distractors.gap_m": Range(Num(0.0, 10.0)),
    "camera.elevation_deg": Range(Num(-89.0, 89.0)),
    "camera.azimuth_deg": Range(Num(-360.0, 720.0)),
    "camera.damaged_azimuth_window_deg": Num(0.0, 180.0),
    "camera.focal_mm": Range(Num(1.0, 1000.0)),
    "camera.sensor_mm": Num(1.0, 100.0),
    "camera.fill": Range(Num(0.01, 1.0)),
    "camera.jitter": Num(0.0, 1.0),
    "camera.roll_deg": Range(Num(-45.0, 45.0)),
    "target.resting.largest": Num(0.0, 1e6),
    "target.resting.middle": Num(0.0, 1e6),
    "target.resting.smallest": Num(0.0, 1e6),
    "occlusion.share": PROB,
    "occlusion.visibility": Range(PROB),
    "truncation.share": PROB,
    "truncation.range": Range(Num(0.0, 0.95)),
    "environment.luminance": Num(0.0, 100.0, lo_open=True),
    "occlusion.max": PROB,
    "occlusion.attempts": Int(1, 1000),
    "occlusion.precheck_scale": Num(0.01, 1.0),
    "occlusion.render_resamples": Int(0, 20),
    "environment.strength": Range(Num(0.0, 100.0)),
    "environment.rotation_deg": Range(Num(-360.0, 720.0)),
    "effects.floor": Bool(),
    "effects.dof_p": PROB,
    "effects.fstop": Range(Num(0.5, 64.0)),
    "effects.motion_blur_p": PROB,
    "effects.motion_px": Range(Num(0.0, 100.0)),
    "effects.exposure": Range(Num(-10.0, 10.0)),
    "effects.noise_sigma": Range(Num(0.0, 0.5)),
}

BY_KIND = {"damage": DAMAGE, "cardboard": CARDBOARD, "scenes": SCENES}


def bounds(kind: str, key: str) -> tuple[float, float]:
    """(min, max) of a numeric preset value or of a range's ends, for a panel's property."""
    field = BY_KIND[kind][key]
    field = field.item if isinstance(field, Range) else field
    return field.lo, field.hi


def check(kind: str, preset: dict, source=None) -> dict:
    """Every value of ``preset`` against its limits (for presets edited in a panel or built in code)."""
    from ..errors import ConfigError
    from .manifest import get

    for key, field in BY_KIND[kind].items():
        try:
            value = get(preset, key)
        except (KeyError, TypeError):
            raise ConfigError(source, f"{kind} preset lacks {key!r}") from None
        _, err = field.check(value)
        if err:
            raise ConfigError(source, f"{key!r} {err}")
    return check_pairs(kind, preset, source)


def check_pairs(kind: str, preset: dict, source=None) -> dict:
    """Separate keys forming a range (:data:`PAIRS`) in order; a one-line ConfigError otherwise."""
    from ..errors import ConfigError
    from .manifest import get

    for lo_key, hi_key in PAIRS.get(kind, ()):
        if get(preset, lo_key) > get(preset, hi_key):
            raise ConfigError(source, f"{lo_key!r} ({get(preset, lo_key)}) is above {hi_key!r} ({get(preset, hi_key)})")
    return preset


#: Separate keys that form a range: the first may not exceed the second.
PAIRS = {"scenes": (("distractors.min", "distractors.max"),),
         "damage": (("impact.volume_min", "impact.volume_max"),)}
