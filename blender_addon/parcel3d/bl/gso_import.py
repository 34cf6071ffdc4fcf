"""Import GSO models into Blender with their texture, through the same reader the farm uses."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..core.gso import GsoModel, load_model
from ..core.mesh import checked_trimesh
from ..core.objio import read_obj
from .compat import new_material
from .mesh import new_mesh
from .paths import user_dir


def textured_material(name: str, texture: Path | None, image: bpy.types.Image | None = None) -> bpy.types.Material:
    """Principled BSDF fed by the model's texture file or a given ``image`` (plain grey without either)."""
    mat = new_material(name)
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Roughness"].default_value = 0.6
    if texture is not None or image is not None:
        if image is None:
            image = bpy.data.images.load(str(texture), check_existing=True)
        node = mat.node_tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        node.location = (-400, 200)
        mat.node_tree.links.new(node.outputs["Color"], bsdf.inputs["Base Color"])
    else:
        bsdf.inputs["Base Color"].default_value = (0.5, 0.5, 0.5, 1.0)
    return mat


def import_model(source: str | Path, collection: bpy.types.Collection | None = None) -> tuple[bpy.types.Object, GsoModel]:
    """Import one GSO model (folder or zip). Raises Parcel3DError naming the file on bad input."""
    model = load_model(source, user_dir("extracted"))
    obj = read_obj(model.mesh)
    checked_trimesh(obj.vertices, obj.faces, model.mesh)
    me = new_mesh(model.name, obj.vertices, obj.faces, obj.uvs, obj.face_uvs)
    me.materials.append(textured_material(model.name, model.texture))
    ob = bpy.data.objects.new(model.name, me)
    (collection or bpy.context.scene.collection).objects.link(ob)
    ob["parcel3d_model"] = model.name
    ob["parcel3d_source"] = str(model.source)
    ob["parcel3d_brand"] = model.brand
    ob["parcel3d_category"] = model.category
    return ob, model
