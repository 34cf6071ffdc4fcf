"""Bake the cardboard shader's colour into a square texture (Cycles emission bake on a UV plane)."""

from __future__ import annotations

import contextlib
import io
import os
import sys
from pathlib import Path

import bpy
import numpy as np

from ..core.look.cardboard import node_inputs
from .cardboard import cardboard_material
from .mesh import new_mesh


def _bake_plane(material: bpy.types.Material, scene: bpy.types.Scene) -> bpy.types.Object:
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    uvs = verts[:, :2].copy()
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    me = new_mesh("Parcel3D bake plane", verts, faces, uvs, faces)
    me.materials.append(material)
    ob = bpy.data.objects.new("Parcel3D bake plane", me)
    scene.collection.objects.link(ob)
    return ob


@contextlib.contextmanager
def _quiet_stdout():
    """Swallow Blender's "Info: Baking map saved ..." line (C-level stdout), which breaks progress bars."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def bake_pixels(params: dict, size: int, samples: int = 4) -> np.ndarray:
    """(size, size, 4) float display-referred RGBA of the board described by ``params``, top row first.

    Bakes in a scene of its own, removed afterwards: the open file is left as it was.
    """
    scene = bpy.data.scenes.new("Parcel3D bake")
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = int(samples)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.seed = 0
    scene.cycles.sampling_pattern = "TABULATED_SOBOL"
    scene.view_settings.view_transform = "Standard"
    mat = cardboard_material("Parcel3D bake", node_inputs(params), coordinates="UV", tile_m=params["tile_m"],
                             emission_only=True)
    image = bpy.data.images.new("Parcel3D baked", size, size, alpha=False, float_buffer=True)
    image.colorspace_settings.name = "Linear Rec.709"
    node = mat.node_tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    mat.node_tree.nodes.active = node  # the bake writes into the active image node
    ob = _bake_plane(mat, scene)
    try:
        layer = scene.view_layers[0]
        with bpy.context.temp_override(scene=scene, view_layer=layer, active_object=ob, object=ob,
                                       selected_objects=[ob], selected_editable_objects=[ob]):
            layer.objects.active = ob
            ob.select_set(True, view_layer=layer)
            with _quiet_stdout():
                bpy.ops.object.bake(type="EMIT", margin=0, use_clear=True)
        linear = np.empty(size * size * 4, np.float32)
        image.pixels.foreach_get(linear)
    finally:
        mesh = ob.data
        bpy.data.objects.remove(ob, do_unlink=True)
        bpy.data.meshes.remove(mesh)
        bpy.data.materials.remove(mat)
        bpy.data.images.remove(image)
        bpy.data.scenes.remove(scene)
    linear = linear.reshape(size, size, 4)[::-1]
    rgb = np.clip(linear[..., :3], 0.0, 1.0)
    display = np.where(rgb <= 0.0031308, rgb * 12.92, 1.055 * np.power(rgb, 1 / 2.4) - 0.055)
    return np.concatenate([display, np.ones((size, size, 1), np.float32)], axis=-1)


def bake_texture(params: dict, size: int, path: str | Path, samples: int = 4) -> Path:
    """Bake and write an 8-bit RGB PNG at ``path`` (atomically)."""
    from PIL import Image

    from ..core.io.atomic import write_bytes_atomic

    pixels = bake_pixels(params, size, samples)
    rgb8 = np.rint(pixels[..., :3] * 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgb8, "RGB").save(buf, format="PNG", compress_level=6)
    write_bytes_atomic(Path(path), buf.getvalue())
    return Path(path)
