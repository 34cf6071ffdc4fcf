"""Scaled variants of a Blender object: the farm's factors, applied along the object's box axes."""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from ..core.geometry.cuboid import CuboidSettings
from ..core.catalog.variants import VariantSettings, box_scale_matrix, scale_factors
from .classify import classify_object, model_name

COLLECTION = "Parcel3D variants"


def make_variants(ob: bpy.types.Object, seed: int, params: VariantSettings,
                  cuboid: CuboidSettings, spacing: float = 1.5) -> list[bpy.types.Object]:
    """``params.per_model`` scaled copies of ``ob`` in a "Parcel3D variants" collection.

    Factor ``i`` is exactly the farm's ``scale_factors(seed, model, i)``; copies are laid out
    along +X so they can be compared side by side.
    """
    info = classify_object(ob, cuboid, seed)
    obb = info["obb"].transform  # box -> world
    step = spacing * float(max(info["extents"])) * 2.0
    coll = bpy.data.collections.get(COLLECTION) or bpy.data.collections.new(COLLECTION)
    if coll.name not in bpy.context.scene.collection.children:
        bpy.context.scene.collection.children.link(coll)
    name = model_name(ob)
    world = np.array(ob.matrix_world, dtype=np.float64)
    out = []
    for i in range(params.per_model):
        factors = scale_factors(seed, name, i, params)
        # A scale along tilted box axes is not a loc/rot/scale: bake it into the mesh data.
        local = np.linalg.inv(world) @ box_scale_matrix(obb, factors) @ world
        data = ob.data.copy()
        data.transform(Matrix(local.tolist()))
        copy = bpy.data.objects.new(f"{name}_variant_{i:02d}", data)
        copy.matrix_world = Matrix.Translation((step * (i + 1), 0.0, 0.0)) @ ob.matrix_world
        copy["parcel3d_model"] = name
        copy["parcel3d_variant"] = i
        copy["parcel3d_factors"] = [float(f) for f in factors]
        if "parcel3d_source" in ob:  # the damage pipeline starts from the model's files
            copy["parcel3d_source"] = ob["parcel3d_source"]
        coll.objects.link(copy)
        out.append(copy)
    return out
