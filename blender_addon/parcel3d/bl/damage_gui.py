"""Damage in the GUI: drop the active box with the timeline showing it, then apply the dent.

Same preset, sampling, simulation and analysis as ``python -m farm damage``.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from ..core.damage import analyse, drop_parameters, select_frame, volume
from ..core.errors import Parcel3DError
from ..core.sim_mesh import box_template
from ..core.hashing import stable_int
from .classify import classify_object, model_name
from .damage import _ground, setup_drop, world_vertices_at
from .mesh import new_mesh

DROP_SUFFIX, DAMAGED_SUFFIX = "_drop", "_damaged"


def simulate_impact(ob: bpy.types.Object, preset: dict, seed: int, window: tuple[float, float]) -> bpy.types.Object:
    """Add ``<name>_drop`` (the template with a cloth drop) and a ground; pick the frame; show it."""
    info = classify_object(ob, seed=seed)
    extents = np.asarray(info["extents"], float)
    template, faces = box_template(extents, int(preset["template"]["cells_longest"]))
    rest = volume(template, faces)
    params = drop_parameters(preset, stable_int(f"{seed}:{model_name(ob)}:gui"))
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, params["frames"]
    drop = bpy.data.objects.new(ob.name + DROP_SUFFIX, new_mesh(ob.name + DROP_SUFFIX, template, faces))
    scene.collection.objects.link(drop)
    ground = _ground(params["ground_friction"])
    ground.name = ob.name + "_ground"
    setup_drop(drop, params, rest)
    frames = [world_vertices_at(drop, frame) for frame in range(1, params["frames"] + 1)]
    selection = select_frame(frames, faces, rest, *window)
    if selection is None:
        raise Parcel3DError(ob.name, f"no frame with volume ratio in [{window[0]}, {window[1]}]; try another seed "
                                     "or preset")
    scene.frame_set(selection.frame)
    drop["parcel3d_source"] = ob.name
    drop["parcel3d_frame"] = selection.frame
    drop["parcel3d_volume_ratio"] = selection.ratio
    drop["parcel3d_template"] = template.ravel().tolist()
    drop["parcel3d_obb"] = np.asarray(info["obb"].transform).ravel().tolist()
    drop["parcel3d_extents"] = extents.tolist()
    return drop


def apply_damage(drop: bpy.types.Object, preset: dict, seed: int) -> bpy.types.Object:
    """Turn the chosen frame of a drop into ``<source>_damaged`` in the source's box pose."""
    scene = bpy.context.scene
    deformed = world_vertices_at(drop, int(drop["parcel3d_frame"]))
    template = np.asarray(drop["parcel3d_template"], float).reshape(-1, 3)
    faces = np.array([p.vertices[:] for p in drop.data.polygons])
    result = analyse(template, faces, deformed, drop["parcel3d_extents"], preset["tracking"], preset["smoothing"], seed)
    obb = np.asarray(drop["parcel3d_obb"], float).reshape(4, 4)
    name = drop["parcel3d_source"] + DAMAGED_SUFFIX
    damaged = bpy.data.objects.new(name, new_mesh(name, result["vertices"], faces))
    damaged.matrix_world = Matrix(obb.tolist())
    scene.collection.objects.link(damaged)
    damaged["parcel3d_volume_ratio"] = result["volume_ratio"]
    damaged["parcel3d_impact_face"] = result["impact"]["face"]
    damaged["parcel3d_inlier_ratio"] = result["inlier_ratio"]
    damaged["parcel3d_extents"] = list(drop["parcel3d_extents"])  # the original cuboid, for Quantify
    for leftover in (drop, bpy.data.objects.get(drop["parcel3d_source"] + "_ground")):
        if leftover is not None:
            bpy.data.objects.remove(leftover, do_unlink=True)
    return damaged
