"""What differs between the supported Blenders (4.5 LTS, 5.0, 5.3), detected by feature, never by version.

- New materials and worlds: Blender 5 gives them a node tree always; 4.5 only once ``use_nodes`` is
  switched on (``node_tree`` is None before).
- Image output settings: Blender 5 splits the format into ``media_type`` ('IMAGE',
  'MULTI_LAYER_IMAGE', ...) and ``file_format``; 4.5 has ``file_format`` alone.
- Pass names in a multilayer EXR: the object index pass is ``Object Index`` in Blender 5 and
  ``IndexOB`` in 4.5 (depth is ``Depth`` in both); the file says which.
"""

from __future__ import annotations

import bpy


def with_nodes(idblock):
    """``idblock`` (a material or world) with its node tree (Principled BSDF / Background + output)."""
    if idblock.node_tree is None:  # Blender 4.x: nodes are opt-in
        idblock.use_nodes = True
    return idblock


def new_material(name: str) -> bpy.types.Material:
    return with_nodes(bpy.data.materials.new(name))


def new_world(name: str) -> bpy.types.World:
    return with_nodes(bpy.data.worlds.new(name))


def set_output_format(settings: bpy.types.ImageFormatSettings, file_format: str, media_type: str) -> None:
    """``file_format`` ('PNG', 'OPEN_EXR_MULTILAYER', ...), with Blender 5's ``media_type`` set first where it exists."""
    if hasattr(settings, "media_type"):
        settings.media_type = media_type
    settings.file_format = file_format


#: Names of the object index pass in a multilayer EXR, newest first.
OBJECT_INDEX_PASS = ("Object Index", "IndexOB")


def pass_channel(channels: dict, layer: str, names: tuple[str, ...], component: str):
    """``channels["<layer>.<name>.<component>"]`` for the first of ``names`` the file has."""
    for name in names:
        key = f"{layer}.{name}.{component}"
        if key in channels:
            return channels[key]
    raise KeyError(f"{layer}: none of the passes {', '.join(names)} in the render's EXR "
                   f"(channels: {', '.join(sorted(channels))})")


def fcurves(action: bpy.types.Action) -> list:
    """An action's F-curves: ``action.fcurves`` before Blender 5.0, its layered channelbags after."""
    if hasattr(action, "fcurves"):
        return list(action.fcurves)
    curves = []
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                curves += list(bag.fcurves)
    return curves
