"""Authored environment maps: equirectangular HDR panoramas of procedural rooms, rendered by Cycles.

Six room kinds (warehouse aisle, office, hallway, loading dock, doorstep, living room), each
furnished from a seed: textured floors and walls (concrete with painted lines, carpet tiles,
floor tiles, planks, paving, bricks, plaster), shelving with stock, pallets, desks, doors,
windows with mullions and an outside view, pictures, lamps. A panoramic camera at parcel
height (0.5 m) renders each recipe of :mod:`parcel3d.core.envmaps.rooms` to a float EXR. All
textures are procedural shader nodes in world-space metres, so the detail does not depend on
UVs; everything comes from the recipe and its seed.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np

from ..core.envmaps.rooms import ROOMS
from ..core.io.exr import strip_volatile_metadata
from .compat import new_world, set_output_format
from .envmap_geometry import (Room, bookshelf, desk, door, floor_lines, lamps, pallet, picture, plant, rack, shell, sofa, window)
from .envmap_materials import FLOORS_PAVING


# --- the room kinds ---------------------------------------------------------------------------------------------------

def _warehouse_aisle(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    shell(r)
    lamps(r, width=1.5, depth=0.25, rows=(-0.12, 0.12))
    depth = 1.1
    for side in (-1, 1):
        rack(r, side * (sy / 2 - depth / 2 - 0.15), depth, -sx / 2 + 0.5, sx / 2 - 0.5,
              levels=tuple(z for z in (0.1, 1.45, 2.8, 4.15, 5.5) if z < sz - 1.3))
    floor_lines(r, (-1.55, 1.55), -sx / 2, sx / 2)
    for i in range(int(r.rng.integers(2, 5))):
        x = r.u(-sx / 2 + 2, sx / 2 - 2)
        if abs(x) > 1.8:
            pallet(r, x, r.u(-0.6, 0.6), yaw=r.u(-0.2, 0.2))
    door = r.mat("rolldoor", kind="plain", color=(0.7, 0.72, 0.7), metal=0.5, rough=0.4, noise=0.1)
    r.box((sx / 2 - 0.02, 0, 2.2), (0.04, 3.2, 4.4), door)
    exit_sign = r.mat("exit", kind="plain", color=(0.1, 0.7, 0.2), glow=4.0)
    r.box((-sx / 2 + 0.03, 0, 3.0), (0.04, 0.4, 0.15), exit_sign)
    if r.recipe["time"] == "day":
        sky = r.mat("skylight", kind="light", color=(0.85, 0.9, 1.0), strength=3.0)
        for i in range(3):
            r.box((-sx / 3 + i * sx / 3, 0, sz - 0.01), (2.0, 1.2, 0.02), sky)


def _office(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    shell(r, ceiling="tiles")
    lamps(r, width=1.2, depth=0.6, rows=(-0.25, 0.25))
    for i in range(3):
        window(r, sy / 2, -sx / 2 + (i + 0.5) * sx / 3, sx / 3 - 0.6, 0.9, 1.7)
    for i, x in enumerate(np.linspace(-sx / 2 + 1.8, sx / 2 - 1.8, 3)):  # chairs face the camera from >= 1.6 m
        desk(r, float(x), sy / 2 - 1.4 + r.u(-0.2, 0.1), yaw=r.u(-0.1, 0.1))
        if i != 1:
            desk(r, float(x) + r.u(-0.3, 0.3), -sy / 2 + 1.6, yaw=math.pi + r.u(-0.1, 0.1))
    bookshelf(r, -sx / 2 + 2.0, -sy / 2, width=2.0, height=1.9)
    bookshelf(r, -sx / 2 + 4.2, -sy / 2, width=1.6, height=1.2)
    board = r.mat("whiteboard", kind="plain", color=(0.95, 0.95, 0.95), rough=0.15)
    r.box((sx / 2 - 0.02, -0.5, 1.5), (0.02, 2.0, 1.1), board)
    door(r, -sy / 2, sx / 2 - 1.5, colour=(0.6, 0.45, 0.3))
    for _ in range(3):
        picture(r, -sy / 2, r.u(0, sx / 2 - 2.5), r.u(1.4, 1.8), r.u(0.5, 0.9), r.u(0.4, 0.7))
    plant(r, sx / 2 - 0.5, sy / 2 - 0.6, 1.3)
    plant(r, -sx / 2 + 0.5, sy / 2 - 0.6, 1.0)
    cabinet = r.mat("cabinet", kind="plain", color=(0.55, 0.57, 0.6), metal=0.3, rough=0.4)
    for i in range(3):
        r.box((sx / 2 - 0.3, 1.0 + i * 0.5, 0.5), (0.55, 0.48, 1.0), cabinet)


def _hallway(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    shell(r)
    lamps(r, width=0.6, depth=0.6)
    for i, x in enumerate(np.arange(-sx / 2 + 1.5, sx / 2 - 1.0, 3.1)):
        door(r, sy / 2 if i % 2 == 0 else -sy / 2, float(x) + r.u(-0.3, 0.3),
              colour=tuple(r.rng.choice([(0.45, 0.3, 0.2), (0.25, 0.35, 0.45), (0.6, 0.58, 0.5)])))
        picture(r, -sy / 2 if i % 2 == 0 else sy / 2, float(x) + 1.2, 1.5, 0.6, 0.45)
    end = r.mat("endwindow", kind="window", time="day" if r.recipe["time"] == "day" else "night",
                strength=5.0 if r.recipe["time"] == "day" else 0.7, z_range=(0.8, 2.4))
    r.box((sx / 2 - 0.005, 0, 1.6), (0.01, sy * 0.6, 1.6), end)
    bench = r.mat("bench", kind="grain", color=(0.5, 0.35, 0.2), color2=(0.4, 0.27, 0.15))
    r.box((r.u(-3, 3), sy / 2 - 0.25, 0.45), (1.5, 0.4, 0.05), bench)
    red = r.mat("extinguisher", kind="plain", color=(0.7, 0.05, 0.03), rough=0.3)
    r.box((r.u(-5, 5), -sy / 2 + 0.1, 0.4), (0.16, 0.16, 0.5), red)
    board = r.mat("corkboard", kind="plain", color=(0.6, 0.45, 0.3), noise=0.3, noise_scale=30)
    r.box((r.u(-2, 2), sy / 2 - 0.02, 1.5), (1.2, 0.02, 0.8), board)
    for _ in range(6):
        picture(r, sy / 2, r.u(-sx / 2 + 1, sx / 2 - 1), r.u(1.3, 1.7), 0.21, 0.3)
    plant(r, -sx / 2 + 0.4, 0.6, 1.1)


def _loading_dock(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    shell(r)
    lamps(r, width=1.0, depth=1.0, rows=(-0.2, 0.2))
    day = r.recipe["time"] == "day"
    outside = r.mat(f"outside_{r.recipe['time']}", kind="window", time="day" if day else "night",
                    strength=8.0 if day else 0.6, z_range=(1.2, 4.5))
    door = r.mat("rolldoor", kind="plain", color=(0.55, 0.58, 0.6), metal=0.5, rough=0.4, noise=0.1)
    bumper = r.mat("bumper", kind="plain", color=(0.04, 0.04, 0.04), rough=0.9)
    yellow = r.mat("yellow", kind="plain", color=(0.9, 0.7, 0.05), rough=0.5)
    for i, x in enumerate(np.linspace(-sx / 2 + 3, sx / 2 - 3, 4)):
        x = float(x)
        if i in (1, 2) and (day or i == 1):  # open doors show the yard / the night
            r.box((x, sy / 2 - 0.01, 2.4), (3.0, 0.02, 3.6), outside)
            r.box((x, sy / 2 - 0.05, 4.0), (3.2, 0.1, 0.8), door)
        else:
            r.box((x, sy / 2 - 0.02, 2.3), (3.0, 0.04, 3.8), door)
        for dx in (-1.7, 1.7):
            r.box((x + dx, sy / 2 - 0.15, 1.0), (0.25, 0.3, 0.4), bumper)
            r.box((x + dx, sy / 2 - 0.6, 0.6), (0.15, 0.15, 1.2), yellow)
    floor_lines(r, (sy / 2 - 2.5, -sy / 2 + 3.0), -sx / 2, sx / 2)
    for _ in range(int(r.rng.integers(5, 9))):
        x, y = r.u(-sx / 2 + 1.5, sx / 2 - 1.5), r.u(-sy / 2 + 1.5, sy / 2 - 3.5)
        if math.hypot(x, y) > 2.5:
            pallet(r, x, y, yaw=r.u(-0.5, 0.5))
    rack(r, -sy / 2 + 0.7, 1.0, -sx / 2 + 1, sx / 2 - 1, levels=(0.1, 1.5, 2.9))
    office = r.mat("officewin", kind="light", color=(1.0, 0.95, 0.85), strength=3.0 if day else 5.0)
    r.box((-sx / 2 + 0.02, 2.0, 3.8), (0.02, 2.5, 1.0), office)


def _doorstep(r: Room) -> None:
    """Outdoors in front of a house: facade with a door, steps, paving, hedge, fence, houses across, sky and sun."""
    sx, sy, _ = r.recipe["size"]
    evening = r.recipe["time"] != "day"
    r.box((0, 0, -0.1), (60, 60, 0.2), r.mat("floor", **FLOORS_PAVING))
    road = r.mat("asphalt", kind="concrete", color=(0.2, 0.2, 0.21), color2=(0.14, 0.14, 0.15), noise_scale=4.0)
    r.box((0, -9, 0.005), (60, 6, 0.01), road)
    grass = r.mat("grass", kind="plain", color=(0.18, 0.32, 0.1), noise=0.4, noise_scale=25.0, rough=0.9)
    for x in (-7, 7):
        r.box((x, -2.5, 0.01), (8, 5, 0.02), grass)
    bricks = r.mat("bricks", kind="bricks", plane="wall", color=r.recipe["wall"],
                   color2=tuple(np.array(r.recipe["wall"]) * 0.8), mortar=(0.7, 0.68, 0.62))
    facade_y = 2.2
    r.box((0, facade_y + 0.15, 3.0), (16, 0.3, 6.0), bricks)
    door(r, facade_y, 0.0, colour=(0.1, 0.25, 0.35), width=1.0, height=2.1)
    step = r.mat("step", kind="concrete", color=(0.6, 0.6, 0.58), color2=(0.5, 0.5, 0.48))
    r.box((0, facade_y - 0.35, 0.09), (1.8, 0.7, 0.18), step)
    mat_ = r.mat("doormat", kind="carpet", color=(0.3, 0.2, 0.12), color2=(0.25, 0.17, 0.1), mortar=(0.2, 0.14, 0.08))
    r.box((0, facade_y - 0.45, 0.185), (0.9, 0.5, 0.01), mat_)
    for x in (-3.0, 3.0):
        window(r, facade_y, x, 1.6, 0.9, 1.3, panes=(2, 2))
    for x in (-1.8, 1.8):
        window(r, facade_y, x, 0.9, 3.8, 1.2, panes=(1, 2))
    plant(r, -0.9, facade_y - 0.4, 0.9)
    plant(r, 0.95, facade_y - 0.45, 0.7)
    hedge = r.mat("hedge", kind="plain", color=(0.1, 0.28, 0.08), noise=0.5, noise_scale=12.0, rough=0.9)
    for x0 in (-8, 2):
        r.box((x0 + 3, -5.4, 0.6), (6, 0.7, 1.2), hedge, tint=r.tint(0.15))
    fence = r.mat("fence", kind="grain", color=(0.85, 0.85, 0.82), color2=(0.75, 0.75, 0.72))
    for k in range(-12, 13):
        r.box((k * 0.5, -5.9, 0.5), (0.08, 0.05, 1.0), fence)
    for k in range(-6, 7):  # houses across the road
        h = r.u(5, 9)
        r.box((k * 5.5 + r.u(-1, 1), -16, h / 2), (4.8, 4, h), bricks, tint=r.tint(0.25))
    bin_ = r.mat("bin", kind="plain", color=(0.15, 0.3, 0.15), rough=0.5)
    r.box((2.8, facade_y - 0.6, 0.55), (0.6, 0.7, 1.1), bin_)
    lamp = r.mat("porchlamp", kind="light", color=(1.0, 0.8, 0.55), strength=r.recipe["lights"][1] * 5)
    r.box((0.8, facade_y - 0.1, 2.4), (0.15, 0.15, 0.25), lamp)
    # the sky (world) and the sun: a lamp for shadows, a disc seen in the panorama
    world = bpy.context.scene.world
    nt = world.node_tree
    sky = nt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "HOSEK_WILKIE"
    elevation = math.radians(12 if evening else 42)
    azimuth = math.radians(200 if evening else 150)
    sky.sun_direction = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                         math.sin(elevation))
    sky.turbidity = 3.0
    bg = nt.nodes["Background"]
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 0.35 if evening else 1.0
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 1.5 if evening else 4.0
    sun.data.color = (1.0, 0.7, 0.45) if evening else (1.0, 0.96, 0.9)
    sun.data.angle = math.radians(1.0)
    sun.rotation_euler = (math.pi / 2 - elevation, 0.0, azimuth + math.pi / 2)
    bpy.context.scene.collection.objects.link(sun)
    d = 80.0
    disc = r.mat("sundisc", kind="light", color=(1.0, 0.75, 0.5) if evening else (1.0, 0.97, 0.9),
                 strength=200.0 if evening else 800.0)
    r.box(np.array(sky.sun_direction) * d, (1.2, 1.2, 1.2), disc, camera_only=True)


def _living_room(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    shell(r)
    night = r.recipe["time"] != "day"
    window(r, sy / 2, -0.8, 2.2, 0.8, 1.5, panes=(2, 2))
    curtain = r.mat("curtain", kind="plain", color=(0.65, 0.55, 0.42), noise=0.3, noise_scale=15.0, rough=0.95)
    for dx in (-1.45, 1.45):
        r.box((-0.8 + dx, sy / 2 - 0.12, 1.3), (0.5, 0.08, 2.5), curtain, tint=r.tint(0.2))
    rug = r.mat("rug", kind="carpet", color=(0.55, 0.2, 0.15), color2=(0.45, 0.35, 0.2), mortar=(0.8, 0.75, 0.6))
    r.box((0.3, -0.9, 0.006), (2.4, 1.7, 0.012), rug, tint=r.tint(0.2))
    sofa(r, 0.3, -sy / 2 + 0.7, yaw=0.0)
    table = r.mat("table", kind="grain", color=(0.4, 0.26, 0.15), color2=(0.3, 0.19, 0.1), rough=0.35)
    ty = -sy / 2 + 1.75  # between the sofa and the camera, >= 1 m from it
    r.box((0.3, ty, 0.42), (1.1, 0.6, 0.05), table)
    for dx, dy in ((-0.5, -0.25), (0.5, -0.25), (-0.5, 0.25), (0.5, 0.25)):
        r.box((0.3 + dx, ty + dy, 0.2), (0.05, 0.05, 0.4), table)
    tv = r.mat("tv", kind="plain", color=(0.02, 0.02, 0.02), rough=0.1, glow=0.6 if night else 0.0,
               glow_color=(0.3, 0.4, 0.7))
    r.box((sx / 2 - 0.05, 0.2, 1.2), (0.05, 1.3, 0.75), tv)
    r.box((sx / 2 - 0.25, 0.2, 0.25), (0.45, 1.8, 0.5), table)
    bookshelf(r, -sx / 2 + 1.3, -sy / 2, width=1.8, height=2.1)
    for _ in range(4):
        picture(r, sy / 2 if r.rng.random() < 0.3 else -sy / 2, r.u(1.0, sx / 2 - 0.6), r.u(1.4, 1.9),
                 r.u(0.3, 0.8), r.u(0.3, 0.6))
    plant(r, -sx / 2 + 0.4, sy / 2 - 0.5, 1.2)
    door(r, -sy / 2, sx / 2 - 0.8, colour=(0.85, 0.83, 0.78))
    lamp = r.mat("floorlamp", kind="light", color=(1.0, 0.78, 0.5), strength=8.0 if night else 2.0)
    pole = r.mat("steel", kind="plain", color=(0.8, 0.8, 0.82), metal=1.0, rough=0.25)
    r.box((-1.3, -sy / 2 + 0.5, 0.8), (0.03, 0.03, 1.6), pole)
    r.box((-1.3, -sy / 2 + 0.5, 1.65), (0.35, 0.35, 0.3), lamp)
    lamps(r, width=0.5, depth=0.5)


BUILDERS = {"warehouse_aisle": _warehouse_aisle, "office": _office, "hallway": _hallway,
            "loading_dock": _loading_dock, "doorstep": _doorstep, "living_room": _living_room}


def build_room(name: str) -> int:
    """Build map ``name``'s room around the origin (camera at 0.5 m); return the number of boxes."""
    recipe = ROOMS[name]
    scene = bpy.context.scene
    scene.world = new_world("Sky")
    bg = scene.world.node_tree.nodes["Background"]
    night = recipe["time"] != "day"
    bg.inputs["Color"].default_value = (0.02, 0.02, 0.04, 1.0) if night else (0.6, 0.75, 1.0, 1.0)
    bg.inputs["Strength"].default_value = 0.3
    room = Room(recipe)
    BUILDERS[recipe["kind"]](room)
    return room.count


def render_envmap(name: str, path: Path, size=(2048, 1024), samples: int = 4, threads: int = 0,
                  noise_seed: int | None = None) -> Path:
    """Render map ``name`` (a key of :data:`ROOMS`) as an equirectangular float EXR at ``path``, atomically.

    ``threads``: Cycles threads (0: every core); never changes the pixels. ``noise_seed``: Cycles'
    sampling seed instead of the room's (a benchmark's reference must not share the noise it measures)."""
    if name not in ROOMS:
        raise KeyError(f"unknown environment map {name!r} (known: {', '.join(sorted(ROOMS))})")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    build_room(name)
    cam_data = bpy.data.cameras.new("Pano")
    cam_data.type = "PANO"
    cam_data.panorama_type = "EQUIRECTANGULAR"
    cam = bpy.data.objects.new("Pano", cam_data)
    cam.location = (0.0, 0.0, 0.5)
    cam.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.seed = int(ROOMS[name]["seed"] if noise_seed is None else noise_seed)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = True
    scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.cycles.sampling_pattern = "TABULATED_SOBOL"
    scene.cycles.max_bounces, scene.cycles.diffuse_bounces, scene.cycles.glossy_bounces = 4, 2, 2
    scene.cycles.use_light_tree = False  # a few large emitters: the tree only costs here
    scene.cycles.denoising_quality, scene.cycles.denoising_prefilter = "BALANCED", "FAST"
    scene.cycles.sample_clamp_indirect = 10.0  # no fireflies from the small bright lamps
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    # the farm splits the cores between its workers: oversubscribed ones (each taking every core) cost 1.7x
    scene.render.threads_mode = "FIXED" if threads else "AUTO"
    if threads:
        scene.render.threads = threads
    scene.view_settings.view_transform = "Standard"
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
    strip_volatile_metadata(tmp)  # Cycles' render times: the same map must give the same bytes
    tmp.replace(path)
    return path
