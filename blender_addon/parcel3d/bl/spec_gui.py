"""Scene specs in the GUI: open a release scene beside the artist's work, and save what they changed.

Loading builds with the renderer's own :func:`build_scene` into a new scene, so rendering it
gives the farm's pixels; saving reads back what an artist may move (camera, parcels, light
strength and rotation, render size and samples) into a new, validated spec.
"""

from __future__ import annotations

import copy
import json
import math

import bpy
import numpy as np

from ..core.errors import Parcel3DError
from ..core.assets.registry import Registry
from ..core.io.rounding import rounded
from ..core.scenes.spec import validate_spec, with_hash
from ..core.assets.spec_files import resolve
from .scene import build_scene, new_scene

SPEC_KEY = "parcel3d_spec"
RELEASE_KEY = "parcel3d_release"


def load_spec(spec: dict, release, context=None) -> bpy.types.Scene:
    """Build ``spec`` (its assets from the release folder ``release``) into a new scene named after
    it and make that the window's scene."""
    validate_spec(spec, spec.get("scene_id"))
    files = resolve(spec, Registry.load(release), spec["scene_id"])
    scene = new_scene(spec["scene_id"])
    build_scene(spec, files, scene=scene)
    scene[SPEC_KEY] = json.dumps(spec, sort_keys=True)
    scene[RELEASE_KEY] = str(release)
    window = getattr(context or bpy.context, "window", None)
    if window is not None:
        window.scene = scene
    return scene


def scene_spec(scene: bpy.types.Scene) -> dict:
    if SPEC_KEY not in scene:
        raise Parcel3DError(scene.name, "this scene was not loaded from a scene spec")
    return json.loads(scene[SPEC_KEY])


def _matrix(ob: bpy.types.Object) -> np.ndarray:
    return np.array(ob.matrix_world, dtype=np.float64)


def _rigid(ob: bpy.types.Object, m: np.ndarray) -> None:
    scale = np.linalg.norm(m[:3, :3], axis=0)
    if not np.allclose(scale, 1.0, atol=1e-5):
        raise Parcel3DError(ob.name, "is scaled; a spec places parcels rigidly (make scaled variants instead)")


_r9 = rounded


def _by_role(scene: bpy.types.Scene, role: str) -> list[bpy.types.Object]:
    """The scene's objects with this stored role (names change: a second load gets '.001' ones)."""
    return [ob for ob in scene.objects if ob.get("parcel3d_role") == role]


#: Blender stores transforms and values as float32: differences below these are not edits.
MOVE_TOL, VALUE_TOL = 1e-5, 1e-4


def _moved(old, new: np.ndarray) -> bool:
    return not np.allclose(np.asarray(old, float), new, atol=MOVE_TOL, rtol=0)


def _edited(old: float, new: float) -> bool:
    return abs(float(old) - float(new)) > VALUE_TOL * max(1.0, abs(float(old)))


def spec_from_scene(scene: bpy.types.Scene) -> dict:
    """The loaded spec updated with the scene's current camera, parcels, environment and render size.

    Only what the artist changed is rewritten: an untouched scene gives back the very spec it
    was loaded from (same hash, so its preview is the farm's scene).
    """
    spec = copy.deepcopy(scene_spec(scene))
    targets = _by_role(scene, "target")
    if len(targets) != 1:
        raise Parcel3DError(scene.name, f"has {len(targets)} target parcels (objects with parcel3d_role 'target'); "
                                        "a scene spec has exactly one")
    target = targets[0]
    old = np.asarray(spec["target"]["matrix"], float)
    new = _matrix(target)
    _rigid(target, new)
    if _moved(old, new):
        move = new @ np.linalg.inv(old)  # the rigid motion the artist applied to the parcel
        box = spec["target"]["box"]
        box["R_world"] = _r9(move[:3, :3] @ np.asarray(box["R_world"], float))
        box["center_world"] = _r9(move[:3, :3] @ np.asarray(box["center_world"], float) + move[:3, 3])
        spec["target"]["matrix"] = _r9(new)
        if spec["target"]["damage"]:
            d = spec["target"]["damage"]
            direction = move[:3, :3] @ np.asarray(d["impact_direction_world"], float)
            d["impact_direction_world"] = rounded(direction, 6)
            d["impact_azimuth_deg"] = round(float(np.degrees(np.arctan2(direction[1], direction[0])) % 360.0), 6)
    kept = []
    by_id = {ob.pass_index: ob for ob in _by_role(scene, "distractor")}
    for d in spec["distractors"]:
        ob = by_id.get(d["instance_id"])
        if ob is None:  # deleted by the artist
            continue
        m = _matrix(ob)
        _rigid(ob, m)
        kept.append({**d, "matrix": _r9(m)} if _moved(d["matrix"], m) else d)
    spec["distractors"] = [{**d, "instance_id": k + 2} for k, d in enumerate(kept)]
    cam = scene.camera
    cam_m = _matrix(cam)
    _rigid(cam, cam_m)
    c = spec["camera"]
    if _moved(c["matrix"], cam_m):
        c["matrix"] = _r9(cam_m)
        look = np.asarray(c["look_at"], float)
        offset = cam_m[:3, 3] - look
        c["distance_m"] = float(np.linalg.norm(offset))
        c["elevation_deg"] = float(np.degrees(math.asin(offset[2] / max(c["distance_m"], 1e-12))))
        c["azimuth_deg"] = float(np.degrees(math.atan2(offset[1], offset[0])) % 360.0)
    if _edited(c["focal_mm"], cam.data.lens):
        c["focal_mm"] = float(cam.data.lens)
    world = scene.world
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    mapping = next(n for n in world.node_tree.nodes if n.type == "MAPPING")
    env = spec["environment"]
    strength = float(bg.inputs["Strength"].default_value)
    rotation = float(np.degrees(mapping.inputs["Rotation"].default_value[2]))
    if _edited(env["strength"], strength):
        env["strength"] = strength
    if _edited(env["rotation_deg"], rotation):
        env["rotation_deg"] = rotation
    r = spec["render"]
    r["width"], r["height"] = int(scene.render.resolution_x), int(scene.render.resolution_y)
    r["samples"] = int(scene.cycles.samples)
    from ..core.scenes.spec import referenced_assets

    spec["assets"] = {i: spec["assets"][i] for i in sorted(referenced_assets(spec))}
    return validate_spec(with_hash(spec), scene.name)
