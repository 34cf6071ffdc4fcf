"""The Damage panel's edited values on top of a damage preset."""

from __future__ import annotations

import json

from ..core.damage.drop import check_preset
from .presets_store import load as load_preset


def load(key: str) -> dict:
    return load_preset("damage", key)


def with_overrides(preset: dict, settings) -> dict:
    """The preset with the panel's edited values as fixed (zero-width) ranges."""
    if not settings.damage_override:
        return preset
    out = json.loads(json.dumps(preset))
    out["drop"]["height_m"] = [settings.damage_height] * 2
    out["material"]["mass"] = [settings.damage_mass] * 2
    out["material"]["pressure_factor"] = [settings.damage_pressure] * 2
    out["material"]["bending_stiffness"] = [settings.damage_bending] * 2
    out["material"]["stiffness"] = [settings.damage_stiffness] * 2
    out["drop"]["orientation"] = settings.damage_orientation
    out["drop"]["frames"] = settings.damage_frames
    out["template"]["cells_longest"] = settings.damage_cells
    out["smoothing"]["iterations"] = settings.damage_smoothing
    out["surface"]["water_p"], out["surface"]["scuff_p"] = settings.damage_water, settings.damage_scuff
    out["surface"]["torn_label_p"] = settings.damage_torn
    if out["mechanism"] == "crush":
        out["crush"]["face"] = settings.damage_face
        out["crush"]["compression"] = [settings.damage_compression] * 2
    elif out["mechanism"] == "impact":
        out["impact"]["face"] = settings.damage_face
        out["impact"]["tool"] = settings.damage_tool
        out["impact"]["depth_rel"] = [settings.damage_depth] * 2
        out["impact"]["size_rel"] = [settings.damage_tool_size] * 2
        out["impact"]["puncture_p"] = settings.damage_puncture
    elif out["mechanism"] == "sequence":
        out["sequence"]["hits"] = [settings.damage_hits] * 2
    return check_preset(out, "the Damage panel")
