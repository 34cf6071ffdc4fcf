"""Damage quantification in the GUI: colour a damaged mesh by its deformation and keep the numbers.

The mesh's local frame is taken as the original box's frame (what Apply Damage and the release's GT
meshes give); the cuboid is ``parcel3d_extents`` when Apply Damage recorded it, else the mesh's own
local bounding box (a dent rarely moves every point of a face). Same computation as
``python -m farm damage-report``.
"""

from __future__ import annotations

import json

import bpy
import numpy as np

from ..core.analysis.colors import deformation_colours, srgb_to_linear
from ..core.analysis.deformation import DamageParams, quantify, surface_depth
from ..core.errors import Parcel3DError

COLOUR_ATTRIBUTE = "Deformation"      # FLOAT_COLOR per vertex: red = dent, blue = bulge, white = none
VALUE_ATTRIBUTE = "deformation_m"     # FLOAT per vertex: signed depth below the cuboid surface (metres)
RESULT_KEY = "parcel3d_quantified"    # JSON summary on the object, drawn by the Damage panel


def box_frame_mesh(ob: bpy.types.Object) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(vertices (n, 3) float in the box frame, triangles (m, 3) int, extents (3,) float, note)."""
    me = ob.data
    me.calc_loop_triangles()
    v = np.empty(len(me.vertices) * 3, dtype=np.float64)
    me.vertices.foreach_get("co", v)
    tris = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
    me.loop_triangles.foreach_get("vertices", tris)
    v, tris = v.reshape(-1, 3), tris.reshape(-1, 3)
    if len(tris) == 0:
        raise Parcel3DError(ob.name, "mesh has no faces to quantify")
    recorded = ob.get("parcel3d_extents")
    if recorded is not None and len(recorded) == 3:
        return v, tris, np.asarray(recorded, float), "cuboid: the original box recorded by Apply Damage"
    lo, hi = v.min(axis=0), v.max(axis=0)
    return v - (lo + hi) / 2, tris, hi - lo, "cuboid: the mesh's local bounding box (no original box recorded)"


def _set_colours(me: bpy.types.Mesh, depth: np.ndarray, vmax: float) -> None:
    old = me.color_attributes.get(COLOUR_ATTRIBUTE)
    if old is not None and (old.domain != "POINT" or old.data_type != "FLOAT_COLOR"):
        me.color_attributes.remove(old)
        old = None
    attr = old or me.color_attributes.new(COLOUR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    rgb = srgb_to_linear(deformation_colours(depth, vmax))
    attr.data.foreach_set("color", np.column_stack([rgb, np.ones(len(rgb))]).astype(np.float32).ravel())
    me.color_attributes.active_color = attr
    values = me.attributes.get(VALUE_ATTRIBUTE) or me.attributes.new(VALUE_ATTRIBUTE, "FLOAT", "POINT")
    values.data.foreach_set("value", depth.astype(np.float32))
    me.update()


def quantify_object(ob: bpy.types.Object, params: DamageParams = DamageParams()) -> dict:
    """Quantify the damage of a mesh object, colour its vertices, store and return the summary."""
    v, tris, extents, note = box_frame_mesh(ob)
    if (extents <= 0).any():
        raise Parcel3DError(ob.name, f"mesh is flat (extents {np.round(extents, 6).tolist()} m)")
    q = quantify(v, tris, extents, params)
    depth = surface_depth(v, extents)
    vmax = max(float(np.abs(depth).max()), q.record["deformation_max_m"], 1e-3)
    _set_colours(ob.data, depth, vmax)
    r = q.record
    summary = {"volume_ratio": round(r["volume_ratio"], 4), "voxel_difference": round(r["voxel_difference"], 4),
               "deformed_percent": round(100 * r["deformed_fraction"], 2),
               "max_depth_cm": round(100 * r["deformation_max_m"], 2), "colour_range_cm": round(100 * vmax, 2),
               "regions": [{"location": g["location"], "depth_cm": round(100 * g["depth_max_m"], 2),
                            "area_cm2": round(1e4 * g["area_m2"], 1), "faces": list(g["faces"])} for g in r["regions"]],
               "extents_m": [round(float(e), 6) for e in extents], "note": note}
    ob[RESULT_KEY] = json.dumps(summary)
    return summary
