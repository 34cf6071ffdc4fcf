"""Materials of the authored environment-map rooms: procedural shader node trees in world-space
metres (object coordinates of meshes built in world space), so detail does not depend on UVs."""

from __future__ import annotations

import bpy
import numpy as np

from .compat import new_material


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
