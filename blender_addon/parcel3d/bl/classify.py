"""Cuboid scores and classes for Blender objects (same core code as the catalog)."""

from __future__ import annotations

import bpy

from ..core.geometry.cuboid import CuboidSettings, classify, score_cuboid
from ..core.geometry.mesh import checked_trimesh
from ..core.io.hashing import stable_int
from .mesh import object_triangles


def model_name(ob: bpy.types.Object) -> str:
    """The GSO model name an object was imported from (its own name otherwise)."""
    return str(ob.get("parcel3d_model", ob.name))


def classify_object(ob: bpy.types.Object, params: CuboidSettings, seed: int = 0) -> dict:
    """Score ``ob`` in world space, store the result as custom properties and return it."""
    verts, tris = object_triangles(ob, world=True)
    mesh = checked_trimesh(verts, tris, ob.name)
    score = score_cuboid(mesh, params, seed=stable_int(f"{seed}:{model_name(ob)}"))
    result = {
        "class": classify(score.chamfer, score.normal_consistency, params),
        "chamfer": score.chamfer,
        "normal_consistency": score.normal_consistency,
        "extents": [float(e) for e in score.obb.extents],
        "obb": score.obb,
    }
    ob["parcel3d_class"] = result["class"]
    ob["parcel3d_chamfer"] = result["chamfer"]
    ob["parcel3d_normal_consistency"] = result["normal_consistency"]
    ob["parcel3d_extents"] = result["extents"]
    return result
