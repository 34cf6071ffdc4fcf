"""Authored environment maps: equirectangular HDR panoramas of procedural rooms, rendered by Cycles.

Six room kinds (warehouse aisle, office, hallway, loading dock, doorstep, living room), each
furnished from a seed: textured floors and walls (concrete with painted lines, carpet tiles,
floor tiles, planks, paving, bricks, plaster), shelving with stock, pallets, desks, doors,
windows with mullions and an outside view, pictures, lamps. A panoramic camera at parcel
height (0.5 m) renders each recipe of :mod:`parcel3d.core.envmap_rooms` to a float EXR. All
textures are procedural shader nodes in world-space metres, so the detail does not depend on
UVs; everything comes from the recipe and its seed.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np

from ..core.envmap_rooms import ROOMS
from .compat import new_material, new_world, set_output_format
from .mesh import new_mesh

_QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
_TRIS = np.array([t for a, b, c, d in _QUADS for t in ((a, b, c), (a, c, d))])
_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


# --- materials: node trees in world-space metres (object coordinates of meshes built in world space) ---------------

def _link(nt, a, b):
    nt.links.new(a, b)


def _node(nt, kind, **inputs):
    n = nt.nodes.new(kind)
    for key, value in inputs.items():
        n.inputs[key].default_value = value
    return n


def _coords(nt, plane: str):
    """2D texture coordinates: ``floor`` (x, y), ``wall`` (x + y, z): walls run along x or y."""
    tc = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    _link(nt, tc.outputs["Object"], sep.inputs[0])
    comb = nt.nodes.new("ShaderNodeCombineXYZ")
    if plane == "wall":
        add = _node(nt, "ShaderNodeMath")
        add.operation = "ADD"
        _link(nt, sep.outputs[0], add.inputs[0])
        _link(nt, sep.outputs[1], add.inputs[1])
        _link(nt, add.outputs[0], comb.inputs[0])
        _link(nt, sep.outputs[2], comb.inputs[1])
    else:
        _link(nt, sep.outputs[0], comb.inputs[0])
        _link(nt, sep.outputs[1], comb.inputs[1])
    return comb.outputs[0], tc.outputs["Object"]


def _mix(nt, a, b, fac, blend="MIX"):
    m = nt.nodes.new("ShaderNodeMix")
    m.data_type, m.blend_type = "RGBA", blend
    sockets = {i.identifier: i for i in m.inputs}
    for sock, val in (("A_Color", a), ("B_Color", b), ("Factor_Float", fac)):
        if isinstance(val, bpy.types.NodeSocket):
            _link(nt, val, sockets[sock])
        else:
            sockets[sock].default_value = val
    return next(o for o in m.outputs if o.identifier == "Result_Color")


def _rgba(c):
    return (*[float(v) for v in c[:3]], 1.0)


def _pattern(nt, spec: dict):
    """The colour socket of a surface pattern, with ``fine`` grain (centimetre-scale noise) on top."""
    colour = _base_pattern(nt, spec)
    fine = float(spec.get("fine", 0.0))
    if fine:
        _, xyz = _coords(nt, "floor")
        grain = _node(nt, "ShaderNodeTexNoise", Scale=float(spec.get("fine_scale", 70.0)), Detail=2.0)
        _link(nt, xyz, grain.inputs["Vector"])
        colour = _mix(nt, colour, grain.outputs[1], fine, "OVERLAY")
    return colour


def _base_pattern(nt, spec: dict):
    kind = spec.get("kind", "plain")
    c1, c2 = _rgba(spec.get("color", (0.7, 0.7, 0.7))), _rgba(spec.get("color2", spec.get("color", (0.6, 0.6, 0.6))))
    uv, xyz = _coords(nt, spec.get("plane", "floor"))
    noise = _node(nt, "ShaderNodeTexNoise", Scale=float(spec.get("noise_scale", 3.0)), Detail=6.0)
    _link(nt, xyz, noise.inputs["Vector"])
    if kind in ("planks", "tiles", "bricks", "paving", "carpet", "ceiling"):
        brick = nt.nodes.new("ShaderNodeTexBrick")
        w, h, mortar = {"planks": (1.2, 0.15, 0.003), "tiles": (0.4, 0.4, 0.006), "bricks": (0.24, 0.075, 0.011),
                        "paving": (0.2, 0.1, 0.008), "carpet": (0.5, 0.5, 0.002),
                        "ceiling": (0.6, 0.6, 0.012)}[kind]
        brick.offset = {"planks": 0.37, "tiles": 0.0, "bricks": 0.5, "paving": 0.5, "carpet": 0.0, "ceiling": 0.0}[kind]
        brick.inputs["Scale"].default_value = 1.0
        brick.inputs["Brick Width"].default_value = w
        brick.inputs["Row Height"].default_value = h
        brick.inputs["Mortar Size"].default_value = mortar
        brick.inputs["Bias"].default_value = 0.0
        brick.inputs["Color1"].default_value = c1
        brick.inputs["Color2"].default_value = c2
        brick.inputs["Mortar"].default_value = _rgba(spec.get("mortar", (0.2, 0.2, 0.2)))
        _link(nt, uv, brick.inputs["Vector"])
        colour = brick.outputs["Color"]
        if kind == "planks":  # wood grain along the boards
            wave = _node(nt, "ShaderNodeTexWave", Scale=2.5, Distortion=6.0, Detail=3.0)
            wave.bands_direction = "X"
            _link(nt, xyz, wave.inputs["Vector"])
            colour = _mix(nt, colour, _rgba(np.array(c1[:3]) * 0.6), wave.outputs[1], "MIX")
            colour = _mix(nt, brick.outputs["Color"], colour, 0.45)
        elif kind == "carpet":  # fine fibres
            fine = _node(nt, "ShaderNodeTexNoise", Scale=180.0, Detail=2.0)
            _link(nt, xyz, fine.inputs["Vector"])
            colour = _mix(nt, colour, fine.outputs[1], 0.12, "OVERLAY")
        return _mix(nt, colour, noise.outputs[1], 0.08, "OVERLAY")
    if kind == "concrete":
        ramp = nt.nodes.new("ShaderNodeValToRGB")
        ramp.color_ramp.elements[0].color, ramp.color_ramp.elements[1].color = c2, c1
        ramp.color_ramp.elements[0].position, ramp.color_ramp.elements[1].position = 0.35, 0.65
        _link(nt, noise.outputs[0], ramp.inputs[0])
        spots = _node(nt, "ShaderNodeTexVoronoi", Scale=7.0)
        _link(nt, xyz, spots.inputs["Vector"])
        stains = _mix(nt, ramp.outputs[0], _rgba(np.array(c2[:3]) * 0.7), spots.outputs[0], "MULTIPLY")
        colour = _mix(nt, ramp.outputs[0], stains, 0.35)
        joints = nt.nodes.new("ShaderNodeTexBrick")  # saw-cut expansion joints every 4 m
        joints.offset = 0.0
        for key, val in (("Scale", 1.0), ("Brick Width", 4.0), ("Row Height", 4.0), ("Mortar Size", 0.008),
                         ("Color1", (1, 1, 1, 1)), ("Color2", (1, 1, 1, 1)), ("Mortar", (0.45, 0.45, 0.45, 1))):
            joints.inputs[key].default_value = val
        _link(nt, uv, joints.inputs["Vector"])
        return _mix(nt, colour, joints.outputs["Color"], 1.0, "MULTIPLY")
    if kind == "art":  # abstract pictures and posters
        vor = _node(nt, "ShaderNodeTexVoronoi", Scale=float(spec.get("noise_scale", 4.0)))
        _link(nt, xyz, vor.inputs["Vector"])
        return _mix(nt, vor.outputs["Color"], c1, 0.35)
    if kind == "grain":  # wooden furniture
        wave = _node(nt, "ShaderNodeTexWave", Scale=4.0, Distortion=8.0, Detail=2.0)
        _link(nt, xyz, wave.inputs["Vector"])
        return _mix(nt, c1, c2, wave.outputs[1])
    return _mix(nt, c1, noise.outputs[1], float(spec.get("noise", 0.06)), "OVERLAY")


def _tinted(nt, colour):
    """``colour`` times the object's colour (``Object.color``: per-object variation without more materials)."""
    info = nt.nodes.new("ShaderNodeObjectInfo")
    return _mix(nt, colour, info.outputs["Color"], 1.0, "MULTIPLY")


def _window_view(nt, spec: dict):
    """Emission of a window pane: sky gradient over a skyline (day), or a dark city with lit windows (night)."""
    tc = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    _link(nt, tc.outputs["Object"], sep.inputs[0])
    along = _node(nt, "ShaderNodeMath")
    along.operation = "ADD"
    _link(nt, sep.outputs[0], along.inputs[0])
    _link(nt, sep.outputs[1], along.inputs[1])
    lo, hi = spec["z_range"]
    rel = _node(nt, "ShaderNodeMapRange")
    rel.inputs["From Min"].default_value, rel.inputs["From Max"].default_value = lo, hi
    _link(nt, sep.outputs[2], rel.inputs["Value"])
    horizon = _node(nt, "ShaderNodeTexNoise", Scale=0.9, Detail=1.0)
    comb = nt.nodes.new("ShaderNodeCombineXYZ")
    _link(nt, along.outputs[0], comb.inputs[0])
    _link(nt, comb.outputs[0], horizon.inputs["Vector"])
    skyline = _node(nt, "ShaderNodeMath")
    skyline.operation = "LESS_THAN"  # 1 below the skyline (buildings / trees), 0 sky
    _link(nt, rel.outputs[0], skyline.inputs[0])
    scale = _node(nt, "ShaderNodeMath")
    scale.operation = "MULTIPLY_ADD"
    _link(nt, horizon.outputs[0], scale.inputs[0])
    scale.inputs[1].default_value, scale.inputs[2].default_value = 0.7, 0.05
    _link(nt, scale.outputs[0], skyline.inputs[1])
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    day = spec["time"] == "day"
    ramp.color_ramp.elements[0].color = (0.95, 0.9, 0.85, 1) if day else (0.05, 0.05, 0.12, 1)
    ramp.color_ramp.elements[1].color = (0.45, 0.62, 0.95, 1) if day else (0.01, 0.01, 0.04, 1)
    _link(nt, rel.outputs[0], ramp.inputs[0])
    if day:
        ground = (0.25, 0.3, 0.22, 1)
        lit = ground
    else:
        cells = _node(nt, "ShaderNodeTexVoronoi", Scale=9.0)
        wall3 = nt.nodes.new("ShaderNodeCombineXYZ")
        _link(nt, along.outputs[0], wall3.inputs[0])
        _link(nt, sep.outputs[2], wall3.inputs[1])
        _link(nt, wall3.outputs[0], cells.inputs["Vector"])
        on = _node(nt, "ShaderNodeMath")
        on.operation = "GREATER_THAN"
        on.inputs[1].default_value = 0.8
        _link(nt, cells.outputs["Color"], on.inputs[0])
        lit = _mix(nt, (0.01, 0.01, 0.015, 1), (1.0, 0.75, 0.4, 1), on.outputs[0])
    return _mix(nt, ramp.outputs[0], lit, skyline.outputs[0])


def make_material(name: str, spec: dict) -> bpy.types.Material:
    mat = new_material(name)
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    out = nt.nodes["Material Output"]
    kind = spec.get("kind", "plain")
    if kind in ("light", "window"):
        emit = nt.nodes.new("ShaderNodeEmission")
        emit.inputs["Strength"].default_value = float(spec["strength"])
        if kind == "window":
            _link(nt, _window_view(nt, spec), emit.inputs["Color"])
        else:
            emit.inputs["Color"].default_value = _rgba(spec.get("color", (1, 1, 1)))
        _link(nt, emit.outputs[0], out.inputs["Surface"])
        return mat
    _link(nt, _tinted(nt, _pattern(nt, spec)), bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = float(spec.get("rough", 0.75))
    bsdf.inputs["Metallic"].default_value = float(spec.get("metal", 0.0))
    if spec.get("glow"):  # screens, exit signs
        bsdf.inputs["Emission Color"].default_value = _rgba(spec.get("glow_color", spec.get("color")))
        bsdf.inputs["Emission Strength"].default_value = float(spec["glow"])
    return mat


FLOORS_PAVING = dict(kind="paving", color=(0.58, 0.54, 0.5), color2=(0.44, 0.42, 0.4), mortar=(0.28, 0.28, 0.26),
                     fine=0.3, fine_scale=80.0)


# --- geometry ---------------------------------------------------------------------------------------------------------

class Room:
    """Boxes with shared materials, built in world space (object coordinates = world metres)."""

    def __init__(self, recipe: dict):
        self.recipe = recipe
        self.rng = np.random.default_rng(int(recipe["seed"]))
        self.materials: dict[str, bpy.types.Material] = {}
        self.count = 0

    def mat(self, key: str, **spec) -> bpy.types.Material:
        if key not in self.materials:
            self.materials[key] = make_material(key, spec)
        return self.materials[key]

    def box(self, centre, size, mat, tint=(1, 1, 1), yaw: float = 0.0, camera_only: bool = False):
        v = _SIGNS * np.asarray(size, float) / 2
        if yaw:
            c, s = math.cos(yaw), math.sin(yaw)
            v = v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        v = v + np.asarray(centre, float)
        self.count += 1
        ob = bpy.data.objects.new(f"b{self.count}", new_mesh(f"b{self.count}", v, _TRIS))
        ob.data.materials.append(mat)
        ob.color = (*[float(t) for t in tint], 1.0)
        if camera_only:  # seen in the panorama, lights nothing (the sun disc)
            for ray in ("visible_diffuse", "visible_glossy", "visible_transmission", "visible_volume_scatter",
                        "visible_shadow"):
                setattr(ob, ray, False)
        bpy.context.scene.collection.objects.link(ob)
        return ob

    def u(self, lo, hi):
        return float(self.rng.uniform(lo, hi))

    def tint(self, spread=0.15):
        return tuple(float(v) for v in 1.0 + self.rng.uniform(-spread, spread, 3))


def _shell(r: Room, ceiling: str = "plain") -> None:
    """Floor, walls with skirting, ceiling of the room's size."""
    sx, sy, sz = r.recipe["size"]
    t = 0.2
    floor = r.recipe["floor"]
    floors = {"concrete": dict(kind="concrete", color=(0.52, 0.52, 0.5), color2=(0.34, 0.34, 0.34), noise_scale=1.2,
                               rough=0.6, fine=0.25, fine_scale=90.0),
              "carpet": dict(kind="carpet", color=(0.3, 0.33, 0.42), color2=(0.2, 0.22, 0.28), mortar=(0.17, 0.18, 0.22),
                             fine=0.35, fine_scale=120.0),
              "tiles": dict(kind="tiles", color=(0.8, 0.78, 0.74), color2=(0.3, 0.32, 0.36), mortar=(0.5, 0.49, 0.46),
                            rough=0.35, fine=0.12, fine_scale=60.0),
              "planks": dict(kind="planks", color=(0.54, 0.35, 0.2), color2=(0.42, 0.27, 0.15), mortar=(0.1, 0.07, 0.04),
                             rough=0.45, fine=0.15, fine_scale=50.0),
              "paving": FLOORS_PAVING}
    r.box((0, 0, -t / 2), (sx + 2 * t, sy + 2 * t, t), r.mat("floor", **floors[floor]))
    wall = r.mat("wall", kind="plain", color=r.recipe["wall"], plane="wall", noise_scale=2.0, noise=0.1)
    for c, s in [((0, sy / 2 + t / 2, sz / 2), (sx, t, sz)), ((0, -sy / 2 - t / 2, sz / 2), (sx, t, sz)),
                 ((sx / 2 + t / 2, 0, sz / 2), (t, sy, sz)), ((-sx / 2 - t / 2, 0, sz / 2), (t, sy, sz))]:
        r.box(c, s, wall)
    skirting = r.mat("skirting", kind="plain", color=(0.2, 0.19, 0.18), rough=0.4)
    for c, s in [((0, sy / 2 - 0.01, 0.05), (sx, 0.02, 0.1)), ((0, -sy / 2 + 0.01, 0.05), (sx, 0.02, 0.1)),
                 ((sx / 2 - 0.01, 0, 0.05), (0.02, sy, 0.1)), ((-sx / 2 + 0.01, 0, 0.05), (0.02, sy, 0.1))]:
        r.box(c, s, skirting)
    ceil = dict(kind="ceiling", color=(0.88, 0.88, 0.86), color2=(0.84, 0.84, 0.83), mortar=(0.5, 0.5, 0.5)) \
        if ceiling == "tiles" else dict(kind="plain", color=r.recipe["wall"], noise=0.04)
    r.box((0, 0, sz + t / 2), (sx, sy, t), r.mat("ceiling", **ceil))


def _lamps(r: Room, width=1.2, depth=0.3, rows=(0.0,)) -> None:
    sx, sy, sz = r.recipe["size"]
    count, strength = r.recipe["lights"]
    warm = r.recipe["warm"]
    colour = (1.0, 0.95 * warm ** -0.5, 0.85 * warm ** -1.5)
    light = r.mat("lamp", kind="light", color=colour, strength=strength)
    housing = r.mat("housing", kind="plain", color=(0.75, 0.75, 0.75), metal=0.6, rough=0.3)
    for row in rows:
        for i in range(count):
            x = (i + 0.5) / count * sx - sx / 2
            r.box((x, row * sy, sz - 0.04), (width + 0.1, depth + 0.1, 0.06), housing)
            r.box((x, row * sy, sz - 0.075), (width, depth, 0.01), light)


def _window(r: Room, wall_y: float, x: float, width: float, z0: float, height: float, panes=(3, 2)) -> None:
    """A window in the wall at y = wall_y: emissive view, frame and mullions, sill."""
    time = r.recipe["time"]
    strength = {"day": 6.0, "evening": 1.2, "night": 0.8}[time]
    view = r.mat(f"window_{time}", kind="window", time="day" if time == "day" else "night", strength=strength,
                 z_range=(z0, z0 + height))
    side = math.copysign(1, wall_y)
    r.box((x, wall_y - side * 0.005, z0 + height / 2), (width, 0.01, height), view)
    frame = r.mat("frame", kind="plain", color=(0.92, 0.92, 0.9), rough=0.4)
    bar = 0.05
    y = wall_y - side * 0.03
    for i in range(panes[0] + 1):
        r.box((x - width / 2 + i * width / panes[0], y, z0 + height / 2), (bar, 0.06, height + bar), frame)
    for j in range(panes[1] + 1):
        r.box((x, y, z0 + j * height / panes[1]), (width + bar, 0.06, bar), frame)
    r.box((x, wall_y - side * 0.1, z0 - 0.03), (width + 0.2, 0.22, 0.05), frame)


def _door(r: Room, wall_y: float, x: float, colour=(0.45, 0.3, 0.2), width=0.95, height=2.05) -> None:
    side = math.copysign(1, wall_y)
    wood = r.mat(f"door{colour}", kind="grain", color=colour, color2=tuple(np.array(colour) * 0.75), rough=0.5)
    frame = r.mat("doorframe", kind="plain", color=(0.85, 0.84, 0.8), rough=0.4)
    r.box((x, wall_y - side * 0.03, height / 2), (width, 0.05, height), wood)
    for dx in (-1, 1):
        r.box((x + dx * (width / 2 + 0.04), wall_y - side * 0.04, height / 2 + 0.02), (0.08, 0.07, height + 0.08), frame)
    r.box((x, wall_y - side * 0.04, height + 0.06), (width + 0.16, 0.07, 0.08), frame)
    r.box((x + width * 0.38, wall_y - side * 0.08, 1.0), (0.12, 0.04, 0.03),
          r.mat("steel", kind="plain", color=(0.8, 0.8, 0.82), metal=1.0, rough=0.25))


def _picture(r: Room, wall_y: float, x: float, z: float, w: float, h: float) -> None:
    side = math.copysign(1, wall_y)
    r.box((x, wall_y - side * 0.015, z), (w + 0.06, 0.03, h + 0.06), r.mat("picframe", kind="plain", color=(0.1, 0.09, 0.08)))
    art = r.mat(f"art{r.count % 5}", kind="art", color=tuple(r.rng.uniform(0.2, 0.9, 3)), noise_scale=r.u(2, 8))
    r.box((x, wall_y - side * 0.032, z), (w, 0.005, h), art)


def _cartons(r: Room, x0, x1, y0, y1, z, max_h, fill=0.85) -> None:
    """Cardboard boxes of varied sizes packed along x on a shelf or pallet."""
    carton = r.mat("carton", kind="plain", color=(0.62, 0.45, 0.28), noise_scale=6.0, noise=0.12, rough=0.85)
    label = r.mat("label", kind="plain", color=(0.92, 0.92, 0.9), rough=0.6)
    x = x0
    while x < x1 - 0.15:
        w = min(r.u(0.25, 0.7), x1 - x)
        d = (y1 - y0) * r.u(0.7, 0.98)
        h = min(max_h, r.u(0.2, 0.6))
        if r.rng.random() < fill:
            yc = (y0 + y1) / 2
            grey = r.rng.random() < 0.15
            tint = (0.55, 0.55, 0.55) if grey else r.tint(0.18)
            r.box((x + w / 2, yc, z + h / 2), (w * 0.96, d, h), carton, tint=tint)
            if r.rng.random() < 0.5:  # a shipping label on the aisle side
                face = y0 if abs(y0) < abs(y1) else y1
                r.box((x + w / 2, face + math.copysign(0.003, -face), z + h * 0.55), (min(0.15, w * 0.5), 0.004, 0.1), label)
            if h < max_h - 0.3 and r.rng.random() < 0.5:  # stacked
                h2 = min(max_h - h, r.u(0.15, 0.4))
                r.box((x + w / 2, yc, z + h + h2 / 2), (w * 0.8, d * 0.85, h2), carton, tint=r.tint(0.18))
        x += w


def _rack(r: Room, y_centre: float, depth: float, x0: float, x1: float, levels=(0.1, 1.4, 2.7, 4.0)) -> None:
    """Pallet racking: blue uprights, orange beams, stock on every level."""
    upright = r.mat("upright", kind="plain", color=(0.1, 0.25, 0.6), metal=0.4, rough=0.4)
    beam = r.mat("beam", kind="plain", color=(0.9, 0.4, 0.05), metal=0.3, rough=0.45)
    deck = r.mat("deck", kind="grain", color=(0.6, 0.48, 0.32), color2=(0.5, 0.38, 0.24))
    bay = 2.7
    n = max(1, int((x1 - x0) // bay))
    top = levels[-1] + 1.0
    for i in range(n + 1):
        x = x0 + i * bay
        for dy in (-depth / 2, depth / 2):
            r.box((x, y_centre + dy, top / 2), (0.08, 0.08, top), upright)
    for i in range(n):
        xa = x0 + i * bay
        for z in levels:
            for dy in (-depth / 2, depth / 2):
                r.box((xa + bay / 2, y_centre + dy, z), (bay, 0.06, 0.12), beam)
            r.box((xa + bay / 2, y_centre, z + 0.07), (bay - 0.1, depth, 0.02), deck)
            if r.rng.random() < 0.9:
                _cartons(r, xa + 0.08, xa + bay - 0.08, y_centre - depth / 2 + 0.05, y_centre + depth / 2 - 0.05,
                         z + 0.08, min(1.1, 1.2))


def _pallet(r: Room, x, y, yaw=0.0, load=True) -> None:
    wood = r.mat("pallet", kind="grain", color=(0.66, 0.53, 0.36), color2=(0.55, 0.43, 0.28))
    c, s = math.cos(yaw), math.sin(yaw)
    for k in (-1, 0, 1):  # three runners under the deck
        r.box((x - k * 0.45 * s, y + k * 0.45 * c, 0.05), (1.2, 0.1, 0.1), wood, yaw=yaw)
    r.box((x, y, 0.12), (1.2, 1.0, 0.03), wood, yaw=yaw, tint=r.tint(0.08))
    if load:
        wrap = r.mat("wrap", kind="plain", color=(0.7, 0.72, 0.75), rough=0.25, noise=0.2, noise_scale=9.0)
        h = r.u(0.5, 1.4)
        r.box((x, y, 0.135 + h / 2), (1.15, 0.95, h), wrap if r.rng.random() < 0.5 else r.mat(
            "carton", kind="plain", color=(0.62, 0.45, 0.28)), yaw=yaw, tint=r.tint(0.12))


def _floor_lines(r: Room, ys, x0, x1, colour=(0.85, 0.65, 0.05)) -> None:
    paint = r.mat(f"paint{colour}", kind="plain", color=colour, rough=0.5, noise=0.15, noise_scale=8.0)
    for y in ys:
        r.box(((x0 + x1) / 2, y, 0.001), (x1 - x0, 0.1, 0.002), paint)


def _desk(r: Room, x, y, yaw=0.0) -> None:
    top = r.mat("desktop", kind="grain", color=(0.78, 0.7, 0.58), color2=(0.7, 0.6, 0.48), rough=0.4)
    leg = r.mat("steel", kind="plain", color=(0.8, 0.8, 0.82), metal=1.0, rough=0.25)
    r.box((x, y, 0.73), (1.6, 0.8, 0.03), top, yaw=yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    for dx, dy in ((-0.75, -0.35), (0.75, -0.35), (-0.75, 0.35), (0.75, 0.35)):
        r.box((x + dx * c - dy * s, y + dx * s + dy * c, 0.36), (0.04, 0.04, 0.72), leg)
    screen = r.mat(f"screen_{r.recipe['time']}", kind="plain", color=(0.03, 0.03, 0.04), rough=0.2, glow=1.5,
                   glow_color=(0.4, 0.55, 0.8))
    r.box((x - 0.3 * s, y + 0.3 * c, 0.98), (0.6, 0.03, 0.36), screen, yaw=yaw)
    chair = r.mat("chair", kind="plain", color=(0.12, 0.12, 0.14), rough=0.7)
    cx, cy = x + 0.6 * s, y - 0.6 * c
    r.box((cx, cy, 0.46), (0.5, 0.5, 0.08), chair, yaw=yaw, tint=r.tint(0.3))
    r.box((cx + 0.25 * s, cy - 0.25 * c, 0.75), (0.48, 0.06, 0.55), chair, yaw=yaw)
    r.box((cx, cy, 0.23), (0.06, 0.06, 0.42), leg)


def _bookshelf(r: Room, x, y_wall, width=1.6, height=2.0, depth=0.35) -> None:
    side = math.copysign(1, y_wall)
    y = y_wall - side * depth / 2
    wood = r.mat("shelfwood", kind="grain", color=(0.35, 0.22, 0.12), color2=(0.28, 0.17, 0.09))
    for dx in (-width / 2, width / 2):
        r.box((x + dx, y, height / 2), (0.03, depth, height), wood)
    books = r.mat("book", kind="plain", color=(0.8, 0.8, 0.8), rough=0.6)
    for k in range(5):
        z = 0.05 + k * (height - 0.1) / 5
        r.box((x, y, z), (width, depth, 0.025), wood)
        bx = x - width / 2 + 0.03
        while bx < x + width / 2 - 0.06:
            t = r.u(0.025, 0.06)
            h = (height - 0.1) / 5 * r.u(0.6, 0.9)
            if r.rng.random() < 0.88:
                colour = r.rng.choice([(0.6, 0.1, 0.1), (0.1, 0.25, 0.5), (0.15, 0.4, 0.2), (0.8, 0.7, 0.5),
                                       (0.2, 0.2, 0.2), (0.9, 0.9, 0.85), (0.7, 0.45, 0.1)])
                r.box((bx + t / 2, y + side * 0.02, z + 0.0125 + h / 2), (t, depth * 0.8, h), books,
                      tint=tuple(np.array(colour) * r.u(0.8, 1.2)))
            bx += t + 0.002


def _plant(r: Room, x, y, size=1.0) -> None:
    pot = r.mat("pot", kind="plain", color=(0.55, 0.3, 0.2), rough=0.6)
    leaves = r.mat("leaves", kind="plain", color=(0.12, 0.35, 0.1), noise=0.5, noise_scale=20.0, rough=0.6)
    r.box((x, y, 0.2 * size), (0.35 * size, 0.35 * size, 0.4 * size), pot)
    for k in range(7):
        a = k / 7 * 2 * math.pi
        r.box((x + 0.15 * size * math.cos(a), y + 0.15 * size * math.sin(a), (0.55 + 0.3 * (k % 3) / 2) * size),
              (0.25 * size, 0.25 * size, 0.35 * size), leaves, yaw=a, tint=r.tint(0.25))


def _sofa(r: Room, x, y, yaw=0.0) -> None:
    fabric = r.mat("fabric", kind="plain", color=(0.35, 0.4, 0.5), noise=0.15, noise_scale=40.0, rough=0.9)
    tint = r.tint(0.3)
    c, s = math.cos(yaw), math.sin(yaw)
    r.box((x, y, 0.22), (2.0, 0.9, 0.4), fabric, yaw=yaw, tint=tint)
    r.box((x + 0.4 * s, y - 0.4 * c, 0.6), (2.0, 0.2, 0.6), fabric, yaw=yaw, tint=tint)
    for dx in (-1, 1):
        r.box((x + dx * 0.95 * c, y + dx * 0.95 * s, 0.45), (0.15, 0.9, 0.5), fabric, yaw=yaw, tint=tint)


# --- the room kinds ---------------------------------------------------------------------------------------------------

def _warehouse_aisle(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    _shell(r)
    _lamps(r, width=1.5, depth=0.25, rows=(-0.12, 0.12))
    depth = 1.1
    for side in (-1, 1):
        _rack(r, side * (sy / 2 - depth / 2 - 0.15), depth, -sx / 2 + 0.5, sx / 2 - 0.5,
              levels=tuple(z for z in (0.1, 1.45, 2.8, 4.15, 5.5) if z < sz - 1.3))
    _floor_lines(r, (-1.55, 1.55), -sx / 2, sx / 2)
    for i in range(int(r.rng.integers(2, 5))):
        x = r.u(-sx / 2 + 2, sx / 2 - 2)
        if abs(x) > 1.8:
            _pallet(r, x, r.u(-0.6, 0.6), yaw=r.u(-0.2, 0.2))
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
    _shell(r, ceiling="tiles")
    _lamps(r, width=1.2, depth=0.6, rows=(-0.25, 0.25))
    for i in range(3):
        _window(r, sy / 2, -sx / 2 + (i + 0.5) * sx / 3, sx / 3 - 0.6, 0.9, 1.7)
    for i, x in enumerate(np.linspace(-sx / 2 + 1.8, sx / 2 - 1.8, 3)):  # chairs face the camera from >= 1.6 m
        _desk(r, float(x), sy / 2 - 1.4 + r.u(-0.2, 0.1), yaw=r.u(-0.1, 0.1))
        if i != 1:
            _desk(r, float(x) + r.u(-0.3, 0.3), -sy / 2 + 1.6, yaw=math.pi + r.u(-0.1, 0.1))
    _bookshelf(r, -sx / 2 + 2.0, -sy / 2, width=2.0, height=1.9)
    _bookshelf(r, -sx / 2 + 4.2, -sy / 2, width=1.6, height=1.2)
    board = r.mat("whiteboard", kind="plain", color=(0.95, 0.95, 0.95), rough=0.15)
    r.box((sx / 2 - 0.02, -0.5, 1.5), (0.02, 2.0, 1.1), board)
    _door(r, -sy / 2, sx / 2 - 1.5, colour=(0.6, 0.45, 0.3))
    for _ in range(3):
        _picture(r, -sy / 2, r.u(0, sx / 2 - 2.5), r.u(1.4, 1.8), r.u(0.5, 0.9), r.u(0.4, 0.7))
    _plant(r, sx / 2 - 0.5, sy / 2 - 0.6, 1.3)
    _plant(r, -sx / 2 + 0.5, sy / 2 - 0.6, 1.0)
    cabinet = r.mat("cabinet", kind="plain", color=(0.55, 0.57, 0.6), metal=0.3, rough=0.4)
    for i in range(3):
        r.box((sx / 2 - 0.3, 1.0 + i * 0.5, 0.5), (0.55, 0.48, 1.0), cabinet)


def _hallway(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    _shell(r)
    _lamps(r, width=0.6, depth=0.6)
    for i, x in enumerate(np.arange(-sx / 2 + 1.5, sx / 2 - 1.0, 3.1)):
        _door(r, sy / 2 if i % 2 == 0 else -sy / 2, float(x) + r.u(-0.3, 0.3),
              colour=tuple(r.rng.choice([(0.45, 0.3, 0.2), (0.25, 0.35, 0.45), (0.6, 0.58, 0.5)])))
        _picture(r, -sy / 2 if i % 2 == 0 else sy / 2, float(x) + 1.2, 1.5, 0.6, 0.45)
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
        _picture(r, sy / 2, r.u(-sx / 2 + 1, sx / 2 - 1), r.u(1.3, 1.7), 0.21, 0.3)
    _plant(r, -sx / 2 + 0.4, 0.6, 1.1)


def _loading_dock(r: Room) -> None:
    sx, sy, sz = r.recipe["size"]
    _shell(r)
    _lamps(r, width=1.0, depth=1.0, rows=(-0.2, 0.2))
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
    _floor_lines(r, (sy / 2 - 2.5, -sy / 2 + 3.0), -sx / 2, sx / 2)
    for _ in range(int(r.rng.integers(5, 9))):
        x, y = r.u(-sx / 2 + 1.5, sx / 2 - 1.5), r.u(-sy / 2 + 1.5, sy / 2 - 3.5)
        if math.hypot(x, y) > 2.5:
            _pallet(r, x, y, yaw=r.u(-0.5, 0.5))
    _rack(r, -sy / 2 + 0.7, 1.0, -sx / 2 + 1, sx / 2 - 1, levels=(0.1, 1.5, 2.9))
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
    _door(r, facade_y, 0.0, colour=(0.1, 0.25, 0.35), width=1.0, height=2.1)
    step = r.mat("step", kind="concrete", color=(0.6, 0.6, 0.58), color2=(0.5, 0.5, 0.48))
    r.box((0, facade_y - 0.35, 0.09), (1.8, 0.7, 0.18), step)
    mat_ = r.mat("doormat", kind="carpet", color=(0.3, 0.2, 0.12), color2=(0.25, 0.17, 0.1), mortar=(0.2, 0.14, 0.08))
    r.box((0, facade_y - 0.45, 0.185), (0.9, 0.5, 0.01), mat_)
    for x in (-3.0, 3.0):
        _window(r, facade_y, x, 1.6, 0.9, 1.3, panes=(2, 2))
    for x in (-1.8, 1.8):
        _window(r, facade_y, x, 0.9, 3.8, 1.2, panes=(1, 2))
    _plant(r, -0.9, facade_y - 0.4, 0.9)
    _plant(r, 0.95, facade_y - 0.45, 0.7)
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
    _shell(r)
    night = r.recipe["time"] != "day"
    _window(r, sy / 2, -0.8, 2.2, 0.8, 1.5, panes=(2, 2))
    curtain = r.mat("curtain", kind="plain", color=(0.65, 0.55, 0.42), noise=0.3, noise_scale=15.0, rough=0.95)
    for dx in (-1.45, 1.45):
        r.box((-0.8 + dx, sy / 2 - 0.12, 1.3), (0.5, 0.08, 2.5), curtain, tint=r.tint(0.2))
    rug = r.mat("rug", kind="carpet", color=(0.55, 0.2, 0.15), color2=(0.45, 0.35, 0.2), mortar=(0.8, 0.75, 0.6))
    r.box((0.3, -0.9, 0.006), (2.4, 1.7, 0.012), rug, tint=r.tint(0.2))
    _sofa(r, 0.3, -sy / 2 + 0.7, yaw=0.0)
    table = r.mat("table", kind="grain", color=(0.4, 0.26, 0.15), color2=(0.3, 0.19, 0.1), rough=0.35)
    ty = -sy / 2 + 1.75  # between the sofa and the camera, >= 1 m from it
    r.box((0.3, ty, 0.42), (1.1, 0.6, 0.05), table)
    for dx, dy in ((-0.5, -0.25), (0.5, -0.25), (-0.5, 0.25), (0.5, 0.25)):
        r.box((0.3 + dx, ty + dy, 0.2), (0.05, 0.05, 0.4), table)
    tv = r.mat("tv", kind="plain", color=(0.02, 0.02, 0.02), rough=0.1, glow=0.6 if night else 0.0,
               glow_color=(0.3, 0.4, 0.7))
    r.box((sx / 2 - 0.05, 0.2, 1.2), (0.05, 1.3, 0.75), tv)
    r.box((sx / 2 - 0.25, 0.2, 0.25), (0.45, 1.8, 0.5), table)
    _bookshelf(r, -sx / 2 + 1.3, -sy / 2, width=1.8, height=2.1)
    for _ in range(4):
        _picture(r, sy / 2 if r.rng.random() < 0.3 else -sy / 2, r.u(1.0, sx / 2 - 0.6), r.u(1.4, 1.9),
                 r.u(0.3, 0.8), r.u(0.3, 0.6))
    _plant(r, -sx / 2 + 0.4, sy / 2 - 0.5, 1.2)
    _door(r, -sy / 2, sx / 2 - 0.8, colour=(0.85, 0.83, 0.78))
    lamp = r.mat("floorlamp", kind="light", color=(1.0, 0.78, 0.5), strength=8.0 if night else 2.0)
    pole = r.mat("steel", kind="plain", color=(0.8, 0.8, 0.82), metal=1.0, rough=0.25)
    r.box((-1.3, -sy / 2 + 0.5, 0.8), (0.03, 0.03, 1.6), pole)
    r.box((-1.3, -sy / 2 + 0.5, 1.65), (0.35, 0.35, 0.3), lamp)
    _lamps(r, width=0.5, depth=0.5)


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


def render_envmap(name: str, path: Path, size=(2048, 1024), samples: int = 4) -> Path:
    """Render map ``name`` (a key of :data:`ROOMS`) as an equirectangular float EXR at ``path``, atomically."""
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
    scene.cycles.seed = int(ROOMS[name]["seed"])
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
    tmp.replace(path)
    return path
