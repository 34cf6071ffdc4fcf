"""Authored environment maps: equirectangular HDR panoramas of procedural rooms, rendered by Cycles.

Six room kinds (warehouse aisle, office, hallway, loading dock, doorstep, living room) are built
from boxes, emissive light panels and a sky; a panoramic camera at parcel height renders each to a
float EXR. The GUI and the farm use them like any other environment map.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np

from ..core.envmap_rooms import ROOMS
from .compat import new_material, new_world, set_output_format
from .mesh import new_mesh

def _box(name, centre, size, colour, emission=0.0, collection=None):
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    v = signs * np.asarray(size, float) / 2 + np.asarray(centre, float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    ob = bpy.data.objects.new(name, new_mesh(name, v, tris))
    mat = new_material(name)
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.8
    if emission:
        bsdf.inputs["Emission Color"].default_value = (*colour, 1.0)
        bsdf.inputs["Emission Strength"].default_value = emission
    ob.data.materials.append(mat)
    (collection or bpy.context.scene.collection).objects.link(ob)
    return ob


def build_room(kind: str, seed: int) -> None:
    """The room around the origin (camera at parcel height, 0.5 m)."""
    spec = ROOMS[kind]
    rng = np.random.default_rng(seed)
    sx, sy, sz = spec["size"]
    t = 0.2
    _box("floor", (0, 0, -t / 2), (sx, sy, t), spec["floor"])
    _box("ceiling", (0, 0, sz + t / 2), (sx, sy, t), spec["wall"])
    for i, (c, s) in enumerate([((0, sy / 2 + t / 2, sz / 2), (sx, t, sz)), ((0, -sy / 2 - t / 2, sz / 2), (sx, t, sz)),
                                ((sx / 2 + t / 2, 0, sz / 2), (t, sy, sz)), ((-sx / 2 - t / 2, 0, sz / 2), (t, sy, sz))]):
        _box(f"wall{i}", c, s, spec["wall"])
    warm = spec["warm"]
    count, strength = spec["lights"]
    for i in range(count):
        x = (i + 0.5) / count * sx - sx / 2
        _box(f"light{i}", (x, 0, sz - 0.05), (min(1.2, sx / count * 0.6), 0.4, 0.05), (1.0, 0.95 * warm ** -0.5, 0.85),
             emission=strength)
    if spec["window"]:
        _box("window", (sx / 2 - 0.01, 0, sz * 0.5), (0.02, min(sy * 0.5, 3.0), sz * 0.5), (0.85, 0.92, 1.0),
             emission=spec["window"])
    if spec["shelves"]:
        for side in (-1, 1):
            for i in range(int(sx // 3)):
                x = -sx / 2 + 1.5 + i * 3
                colour = tuple(float(c) for c in rng.uniform(0.3, 0.7, 3) * np.array([0.9, 0.6, 0.3]))
                _box(f"shelf{side}_{i}", (x, side * (sy / 2 - 0.6), 1.5), (2.6, 1.0, 3.0), colour)
    for i in range(int(rng.integers(3, 7))):  # clutter: boxes, furniture-sized blocks
        size = rng.uniform([0.3, 0.3, 0.2], [1.2, 1.0, 1.0])
        pos = (rng.uniform(-sx / 2 + 1, sx / 2 - 1), rng.uniform(-sy / 2 + 0.6, sy / 2 - 0.6), size[2] / 2)
        if np.hypot(pos[0], pos[1]) < 1.5:
            continue  # keep the parcel's surroundings free
        _box(f"clutter{i}", pos, size, tuple(float(c) for c in rng.uniform(0.15, 0.8, 3)))


def render_envmap(kind: str, path: Path, seed: int = 0, size=(1024, 512), samples: int = 32) -> Path:
    """Render one room as an equirectangular float EXR at ``path``."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    build_room(kind, seed)
    scene.world = new_world("Sky")
    scene.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.6, 0.75, 1.0, 1.0)
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.3
    cam_data = bpy.data.cameras.new("Pano")
    cam_data.type = "PANO"
    cam_data.panorama_type = "EQUIRECTANGULAR"
    cam = bpy.data.objects.new("Pano", cam_data)
    cam.location = (0.0, 0.0, 0.5)
    cam.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.samples = samples
    scene.cycles.seed = seed
    scene.cycles.use_denoising = True
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    settings = scene.render.image_settings
    set_output_format(settings, "OPEN_EXR", "IMAGE")
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
    for attr in dir(scene.render):
        if attr.startswith("use_stamp"):
            setattr(scene.render, attr, False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial.exr")
    scene.render.filepath = str(tmp)
    bpy.ops.render.render(write_still=True)
    tmp.replace(path)
    return path
