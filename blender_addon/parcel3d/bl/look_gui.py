"""The cardboard look on the artist's own objects: live cardboard material, decals painted into UVs.

Same shader, presets, placement rules and UV-space painting as the farm. Decals are recorded on
the object (``parcel3d_decals``, the spec's decal records) and painted into an RGBA layer mixed
over the live material, so the shader's inputs stay editable after decals are added.
"""

from __future__ import annotations

import json

import bpy
import numpy as np

from ..core.geometry.cuboid import fit_obb
from ..core.look.decals import Placement, _inside_convex
from ..core.errors import Parcel3DError
from ..core.geometry.mesh import checked_trimesh
from ..core.look.surface_texture import Decal, face_extents, paint
from .cardboard import cardboard_material
from .mesh import object_triangles

PAINTED_SIZE = 1024


def apply_cardboard(ob: bpy.types.Object, params: dict, values: dict) -> bpy.types.Material:
    """Give ``ob`` a live cardboard material (object coordinates, metres); remembers ``params``."""
    mat = cardboard_material(f"{ob.name} cardboard", values, coordinates="Object")
    ob.data.materials.clear()
    ob.data.materials.append(mat)
    ob["parcel3d_cardboard"] = json.dumps(params, sort_keys=True)
    ob["parcel3d_decals"] = "[]"
    return mat


def local_box(ob: bpy.types.Object) -> tuple[np.ndarray, np.ndarray]:
    """((4, 4) box -> object frame, (3,) extents) of the object's oriented bounding box."""
    verts, tris = object_triangles(ob, world=False)
    obb = fit_obb(checked_trimesh(verts, tris, ob.name))
    return np.asarray(obb.transform, float), np.asarray(obb.extents, float)


def active_face(ob: bpy.types.Object, box: np.ndarray) -> str:
    """The box face (``+x`` ...) the mesh's active polygon lies on, by its normal."""
    me = ob.data
    index = me.polygons.active
    if index is None or not 0 <= index < len(me.polygons):
        raise Parcel3DError(ob.name, "no active face: select a face in Edit Mode first")
    normal_box = box[:3, :3].T @ np.asarray(me.polygons[index].normal, float)
    axis = int(np.argmax(np.abs(normal_box)))
    return ("+" if normal_box[axis] >= 0 else "-") + "xyz"[axis]


def decal_record(kind: str, artwork: str, aspect: float, face: str, extents, offset, rotation_deg: float,
                 scale: float, where: str | None = None) -> dict:
    """A decal record from panel values; raises when the decal would cross its face's edge.

    ``offset``: centre as fractions of the face (-0.5..0.5); ``scale``: width as a fraction of
    the face's shorter side.
    """
    w, h = face_extents(extents, face)
    width = scale * min(w, h)
    p = Placement(centre=(offset[0] * w, offset[1] * h), size=(width, width / aspect), angle_deg=rotation_deg)
    face_rect = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    if not _inside_convex(p.corners(), face_rect):
        raise Parcel3DError(where, f"the decal would cross the edge of face {face}: make it smaller or move it "
                                   "towards the centre")
    return {"kind": kind, "artwork": artwork, "face": face, "centre": [float(c) for c in p.centre],
            "size": [float(s) for s in p.size], "angle_deg": float(rotation_deg)}


def _image_pixels(image: bpy.types.Image) -> np.ndarray:
    """(h, w, 3) float display values of a Blender image, top row first."""
    w, h = image.size
    px = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(px)
    return px.reshape(h, w, 4)[::-1, :, :3].astype(np.float64)


def _base_image(ob: bpy.types.Object) -> bpy.types.Image | None:
    """The object's original texture (kept aside the first time a decal is painted)."""
    name = ob.get("parcel3d_base_image")
    if name and name in bpy.data.images:
        return bpy.data.images[name]
    for slot in ob.material_slots:
        if slot.material and slot.material.node_tree:
            for node in slot.material.node_tree.nodes:
                if node.type == "TEX_IMAGE" and node.image and node.name != "Decals":
                    ob["parcel3d_base_image"] = node.image.name
                    return node.image
    return None


def _decal_layer_node(mat: bpy.types.Material, image: bpy.types.Image) -> None:
    """Put ``image`` (the decals, RGBA) over whatever feeds the material's base colour."""
    nt = mat.node_tree
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    base = bsdf.inputs["Base Color"]
    below = base.links[0].from_socket if base.is_linked else None
    layer = nt.nodes.new("ShaderNodeTexImage")
    layer.name = layer.label = "Decals"
    layer.image = image
    layer.interpolation = "Linear"
    mix = nt.nodes.new("ShaderNodeMix")
    mix.name = mix.label = "Decals Over"
    mix.data_type, mix.clamp_factor = "RGBA", True
    a, b = [sock for sock in mix.inputs if sock.type == "RGBA"][:2]
    if below is not None:
        nt.links.new(below, a)
    else:
        a.default_value = base.default_value
    nt.links.new(layer.outputs["Color"], b)
    nt.links.new(layer.outputs["Alpha"], mix.inputs["Factor"])
    nt.links.new(next(sock for sock in mix.outputs if sock.type == "RGBA"), base)
    layer.location, mix.location = (bsdf.location.x - 600, bsdf.location.y - 350), (bsdf.location.x - 250, bsdf.location.y - 200)


def _current_inputs(ob: bpy.types.Object) -> dict | None:
    """The live cardboard group's input values (the artist may have tweaked them)."""
    mat = ob.active_material
    node = mat.node_tree.nodes.get("Cardboard") if mat is not None and mat.node_tree else None
    if node is None or node.type != "GROUP":
        return None
    return {sock.name: (tuple(sock.default_value) if hasattr(sock.default_value, "__len__") else sock.default_value)
            for sock in node.inputs if sock.name != "Vector"}


def repaint(ob: bpy.types.Object) -> bpy.types.Image | None:
    """Rebuild the object's material: its base (live cardboard or original texture) with the
    recorded decals painted into a UV-space RGBA layer over it. Returns the layer (None without decals)."""
    from ..core.look.cardboard import node_inputs
    from ..core.look.parcel import read_rgba
    from .gso_import import textured_material
    from .scene import image_from_pixels

    me = ob.data
    if not me.uv_layers:
        raise Parcel3DError(ob.name, "has no UV map to paint decals into")
    if "parcel3d_cardboard" in ob:
        values = _current_inputs(ob) or node_inputs(json.loads(ob["parcel3d_cardboard"]))
        mat = cardboard_material(f"{ob.name} cardboard", values, coordinates="Object")
    else:
        mat = textured_material(f"{ob.name} decals", None, _base_image(ob))
    decals = [Decal(d["face"], Placement(tuple(d["centre"]), tuple(d["size"]), d["angle_deg"]), read_rgba(d["artwork"]))
              for d in json.loads(ob.get("parcel3d_decals", "[]"))]
    name = f"{ob.name} decals"
    if name in bpy.data.images:
        bpy.data.images.remove(bpy.data.images[name])
    layer = None
    if decals:
        verts = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", verts)
        me.calc_loop_triangles()
        tris = np.empty(len(me.loop_triangles) * 3, np.int64)
        me.loop_triangles.foreach_get("vertices", tris)
        loops = np.empty(len(me.loop_triangles) * 3, np.int64)
        me.loop_triangles.foreach_get("loops", loops)
        uv = np.empty(len(me.loops) * 2)
        me.uv_layers.active.data.foreach_get("uv", uv)
        box, extents = local_box(ob)
        pixels, _ = paint(verts.reshape(-1, 3), tris.reshape(-1, 3), uv.reshape(-1, 2), loops.reshape(-1, 3), box,
                          extents, (PAINTED_SIZE, PAINTED_SIZE), decals=decals, transparent=True)
        layer = image_from_pixels(name, np.rint(pixels * 255).astype(np.uint8))
        layer.pack()  # a generated image lives in memory only: packed, it is saved with the .blend
        _decal_layer_node(mat, layer)
    me.materials.clear()
    me.materials.append(mat)
    return layer


def add_decal(ob: bpy.types.Object, record: dict) -> bpy.types.Image:
    decals = json.loads(ob.get("parcel3d_decals", "[]"))
    ob["parcel3d_decals"] = json.dumps(decals + [record])
    return repaint(ob)


def clear_decals(ob: bpy.types.Object) -> None:
    ob["parcel3d_decals"] = "[]"
    repaint(ob)

