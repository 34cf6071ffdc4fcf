"""The Parcel3D cardboard shader: one node group with meaningful inputs, a material around it.

The group works in metres: its ``Vector`` input is a surface position on the board (object
coordinates for a live material, ``UV * tile`` for a bake), so flute spacing and tape width
are physical sizes. Inputs are set from :func:`parcel3d.core.look.cardboard.node_inputs`.
"""

from __future__ import annotations

import math

import bpy

from .compat import new_material

GROUP_NAME = "Parcel3D Cardboard"

#: (name, socket type, default, min, max): the group's inputs in panel order.
INPUTS = (
    ("Vector", "NodeSocketVector", (0.0, 0.0, 0.0), None, None),
    ("Base Tint", "NodeSocketColor", (0.37, 0.21, 0.09, 1.0), None, None),
    ("Fibre Noise", "NodeSocketFloat", 0.35, 0.0, 1.0),
    ("Flute Direction", "NodeSocketFloat", 0.0, -math.pi, math.pi),
    ("Flute Spacing", "NodeSocketFloat", 0.008, 0.0005, 0.05),
    ("Flute Depth", "NodeSocketFloat", 0.4, 0.0, 1.0),
    ("Print Fade", "NodeSocketFloat", 0.1, 0.0, 1.0),
    ("Tape", "NodeSocketFloat", 0.0, 0.0, 1.0),
    ("Tape Width", "NodeSocketFloat", 0.05, 0.0, 0.2),
    ("Tape Offset", "NodeSocketFloat", 0.0, -1.0, 1.0),
    ("Tape Colour", "NodeSocketColor", (0.45, 0.30, 0.12, 1.0), None, None),
    ("Dirt", "NodeSocketFloat", 0.1, 0.0, 1.0),
    ("Scuffs", "NodeSocketFloat", 0.1, 0.0, 1.0),
    ("Roughness", "NodeSocketFloat", 0.75, 0.0, 1.0),
    ("Bump Strength", "NodeSocketFloat", 0.2, 0.0, 1.0),
    ("Seed", "NodeSocketFloat", 0.0, 0.0, 1000.0),
)
OUTPUTS = (("Color", "NodeSocketColor"), ("Roughness", "NodeSocketFloat"), ("Height", "NodeSocketFloat"),
           ("Normal", "NodeSocketVector"))


class _Builder:
    """Small helpers so the graph below reads like the formula it computes."""

    def __init__(self, tree: bpy.types.NodeTree):
        self.tree, self.nodes, self.links = tree, tree.nodes, tree.links

    def link(self, src, dst) -> None:
        self.links.new(src, dst)

    def _feed(self, socket, value) -> None:
        if isinstance(value, bpy.types.NodeSocket):
            self.link(value, socket)
        else:
            socket.default_value = value

    def math(self, op: str, a, b=0.0, c=0.0, clamp: bool = False):
        n = self.nodes.new("ShaderNodeMath")
        n.operation, n.use_clamp = op, clamp
        for sock, v in zip(n.inputs, (a, b, c)):
            self._feed(sock, v)
        return n.outputs[0]

    def noise(self, vector, w, scale: float, detail: float, roughness: float = 0.5):
        n = self.nodes.new("ShaderNodeTexNoise")
        n.noise_dimensions = "4D"
        self._feed(n.inputs["Vector"], vector)
        self._feed(n.inputs["W"], w)
        n.inputs["Scale"].default_value = scale
        n.inputs["Detail"].default_value = detail
        n.inputs["Roughness"].default_value = roughness
        return n.outputs["Fac"]

    def scale_vector(self, vector, factors):
        n = self.nodes.new("ShaderNodeVectorMath")
        n.operation = "MULTIPLY"
        self._feed(n.inputs[0], vector)
        n.inputs[1].default_value = factors
        return n.outputs["Vector"]

    def mix_color(self, factor, a, b, blend: str = "MIX"):
        n = self.nodes.new("ShaderNodeMix")
        n.data_type, n.blend_type, n.clamp_factor = "RGBA", blend, True
        self._feed(n.inputs["Factor"], factor)
        colour_in = [s for s in n.inputs if s.type == "RGBA"]
        self._feed(colour_in[0], a)
        self._feed(colour_in[1], b)
        return next(s for s in n.outputs if s.type == "RGBA")

    def shade(self, colour, factor):
        """``colour * factor`` (a scalar)."""
        grey = self.nodes.new("ShaderNodeCombineColor")
        for sock in grey.inputs[:3]:
            self._feed(sock, factor)
        return self.mix_color(1.0, colour, grey.outputs[0], "MULTIPLY")

    def mask(self, value, threshold, sharpness: float):
        """clamp((value - threshold) * sharpness, 0, 1)."""
        return self.math("MULTIPLY", self.math("SUBTRACT", value, threshold), sharpness, clamp=True)


def _build(tree: bpy.types.NodeTree) -> None:
    for name, socket_type, default, lo, hi in INPUTS:
        sock = tree.interface.new_socket(name, in_out="INPUT", socket_type=socket_type)
        if socket_type != "NodeSocketVector":
            sock.default_value = default
        if lo is not None:
            sock.min_value, sock.max_value = lo, hi
        if name == "Vector":
            sock.hide_value = True
    for name, socket_type in OUTPUTS:
        tree.interface.new_socket(name, in_out="OUTPUT", socket_type=socket_type)
    b = _Builder(tree)
    gin = b.nodes.new("NodeGroupInput")
    gout = b.nodes.new("NodeGroupOutput")
    i = gin.outputs
    vec, seed = i["Vector"], i["Seed"]

    # Flutes: a sine across the board, turned by the flute direction; period = flute spacing.
    rotate = b.nodes.new("ShaderNodeVectorRotate")
    rotate.rotation_type = "Z_AXIS"
    b.link(vec, rotate.inputs["Vector"])
    b.link(i["Flute Direction"], rotate.inputs["Angle"])
    across = b.nodes.new("ShaderNodeSeparateXYZ")
    b.link(rotate.outputs["Vector"], across.inputs["Vector"])
    phase = b.math("MULTIPLY", b.math("DIVIDE", across.outputs["X"], i["Flute Spacing"]), 2 * math.pi)
    flute = b.math("MULTIPLY_ADD", b.math("SINE", phase), 0.5, 0.5)  # 0 in a trough, 1 on a crest

    fibre = b.noise(vec, seed, 900.0, 6.0, 0.6)
    streaks = b.noise(b.scale_vector(vec, (1.0, 14.0, 1.0)), b.math("ADD", seed, 3.0), 60.0, 3.0)
    blotch = b.noise(vec, b.math("ADD", seed, 1.0), 5.0, 3.0)
    specks = b.mask(b.noise(vec, b.math("ADD", seed, 2.0), 260.0, 2.0), 0.68, 8.0)

    # Brightness of the board: fibres, blotches, flutes showing through the liner, dark specks.
    fibre_term = b.math("MULTIPLY_ADD", b.math("SUBTRACT", fibre, 0.5), b.math("MULTIPLY", i["Fibre Noise"], 0.7), 1.0)
    blotch_term = b.math("MULTIPLY_ADD", b.math("SUBTRACT", blotch, 0.5), 0.3, 1.0)
    flute_term = b.math("SUBTRACT", 1.0, b.math("MULTIPLY", b.math("SUBTRACT", 1.0, flute),
                                                b.math("MULTIPLY", i["Flute Depth"], 0.12)))
    speck_term = b.math("SUBTRACT", 1.0, b.math("MULTIPLY", specks, b.math("MULTIPLY", i["Fibre Noise"], 0.5)))
    shade = b.math("MULTIPLY", b.math("MULTIPLY", fibre_term, blotch_term), b.math("MULTIPLY", flute_term, speck_term))
    colour = b.shade(i["Base Tint"], shade)

    # Print fade: sun-bleached, paler patches.
    fade = b.math("MULTIPLY", i["Print Fade"], b.math("MULTIPLY_ADD", blotch, 0.8, 0.2))
    pale = b.mix_color(0.5, b.shade(i["Base Tint"], 1.35), (0.75, 0.72, 0.66, 1.0))
    colour = b.mix_color(b.math("MULTIPLY", fade, 0.4), colour, pale)
    # Scuffs: lighter streaks where the top liner was rubbed off.
    scuff_mask = b.math("MULTIPLY", b.mask(streaks, b.math("SUBTRACT", 0.68, b.math("MULTIPLY", i["Scuffs"], 0.2)), 6.0),
                        i["Scuffs"], clamp=True)
    colour = b.mix_color(scuff_mask, colour, b.shade(i["Base Tint"], 1.45))
    # Dirt: large dark smudges.
    dirt_noise = b.noise(vec, b.math("ADD", seed, 4.0), 2.2, 4.0, 0.55)
    dirt_mask = b.math("MULTIPLY", b.mask(dirt_noise, b.math("SUBTRACT", 0.62, b.math("MULTIPLY", i["Dirt"], 0.2)), 4.0),
                       b.math("MULTIPLY", i["Dirt"], 0.7), clamp=True)
    colour = b.mix_color(dirt_mask, colour, (0.10, 0.085, 0.07, 1.0))
    # Packing tape: one strip along the board's x axis, translucent and glossy.
    along = b.nodes.new("ShaderNodeSeparateXYZ")
    b.link(vec, along.inputs["Vector"])
    distance = b.math("ABSOLUTE", b.math("SUBTRACT", along.outputs["Y"], i["Tape Offset"]))
    half = b.math("MULTIPLY", i["Tape Width"], 0.5)
    inside = b.math("SUBTRACT", 1.0, b.math("MULTIPLY", b.math("SUBTRACT", distance, half), 2000.0), clamp=True)
    tape_mask = b.math("MULTIPLY", inside, i["Tape"], clamp=True)
    tape_colour = b.mix_color(0.5, colour, i["Tape Colour"], "MULTIPLY")
    colour = b.mix_color(b.math("MULTIPLY", tape_mask, 0.85), colour, b.shade(tape_colour, 1.3))
    b.link(colour, gout.inputs["Color"])

    roughness = b.math("SUBTRACT", i["Roughness"], b.math("MULTIPLY", tape_mask, 0.5), clamp=True)
    b.link(roughness, gout.inputs["Roughness"])
    height = b.math("MULTIPLY_ADD", flute, b.math("SUBTRACT", i["Flute Depth"], tape_mask, clamp=True),
                    b.math("MULTIPLY", b.math("SUBTRACT", fibre, scuff_mask), 0.2))
    b.link(height, gout.inputs["Height"])
    bump = b.nodes.new("ShaderNodeBump")
    b.link(i["Bump Strength"], bump.inputs["Strength"])
    bump.inputs["Distance"].default_value = 0.001
    b.link(height, bump.inputs["Height"])
    b.link(bump.outputs["Normal"], gout.inputs["Normal"])


def node_group() -> bpy.types.ShaderNodeTree:
    """The cardboard node group, built once per file (rebuilt if an old one lacks an input)."""
    tree = bpy.data.node_groups.get(GROUP_NAME)
    names = {s.name for s in tree.interface.items_tree if getattr(s, "in_out", "") == "INPUT"} if tree else set()
    if tree is not None and names == {n for n, *_ in INPUTS}:
        return tree
    if tree is not None:
        bpy.data.node_groups.remove(tree)
    tree = bpy.data.node_groups.new(GROUP_NAME, "ShaderNodeTree")
    _build(tree)
    return tree


def set_inputs(group_node: bpy.types.Node, values: dict) -> None:
    """Set the group node's inputs from ``{input name: value}`` (see core.look.cardboard.node_inputs)."""
    for name, value in values.items():
        sock = group_node.inputs[name]
        sock.default_value = tuple(value) if isinstance(value, (list, tuple)) else float(value)


def cardboard_material(name: str, values: dict, coordinates: str = "Object", tile_m: float = 1.0,
                       emission_only: bool = False) -> bpy.types.Material:
    """A material around the cardboard group.

    ``coordinates``: ``"Object"`` (metres on the object, for live use) or ``"UV"`` (UV scaled by
    ``tile_m`` metres, for baking). ``emission_only`` routes the colour to an emission shader,
    which is what a colour bake reads.
    """
    mat = new_material(name)
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    group = nt.nodes.new("ShaderNodeGroup")
    group.node_tree = node_group()
    group.name = group.label = "Cardboard"
    set_inputs(group, values)
    coords = nt.nodes.new("ShaderNodeTexCoord")
    scale = nt.nodes.new("ShaderNodeVectorMath")
    scale.operation = "SCALE"
    scale.inputs["Scale"].default_value = tile_m if coordinates == "UV" else 1.0
    nt.links.new(coords.outputs[coordinates], scale.inputs[0])
    nt.links.new(scale.outputs["Vector"], group.inputs["Vector"])
    if emission_only:
        shader = nt.nodes.new("ShaderNodeEmission")
        nt.links.new(group.outputs["Color"], shader.inputs["Color"])
        nt.links.new(shader.outputs[0], out.inputs["Surface"])
    else:
        shader = nt.nodes.new("ShaderNodeBsdfPrincipled")
        nt.links.new(group.outputs["Color"], shader.inputs["Base Color"])
        nt.links.new(group.outputs["Roughness"], shader.inputs["Roughness"])
        nt.links.new(group.outputs["Normal"], shader.inputs["Normal"])
        nt.links.new(shader.outputs[0], out.inputs["Surface"])
    for k, node in enumerate((coords, scale, group, shader, out)):
        node.location = (-900 + 250 * k, 0)
    return mat
