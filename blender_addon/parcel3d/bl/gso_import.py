"""Import GSO models into Blender with their texture, through the same reader the farm uses."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..core.errors import Parcel3DError
from ..core.catalog.gso import GsoModel, load_model
from ..core.geometry.mesh import checked_trimesh
from ..core.io.objio import read_obj
from .compat import new_material
from .mesh import new_mesh


def load_image(path: str | Path, what: str = "image") -> bpy.types.Image:
    """An image Blender has really decoded: a file it cannot read would render as magenta."""
    try:
        image = bpy.data.images.load(str(path), check_existing=True)
        width, height = image.size  # acquires the image buffer, i.e. decodes the file now
    except RuntimeError as exc:
        raise Parcel3DError(path, f"Blender cannot load the {what}: {' '.join(str(exc).split())}") from None
    if width < 1 or height < 1 or not image.has_data:
        raise Parcel3DError(path, f"Blender cannot decode the {what} (it would render as missing-texture magenta)")
    return image


def textured_material(name: str, texture: Path | None, image: bpy.types.Image | None = None) -> bpy.types.Material:
    """Principled BSDF fed by the model's texture file or a given ``image`` (plain grey without either)."""
    mat = new_material(name)
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Roughness"].default_value = 0.6
    if texture is not None or image is not None:
        if image is None:
            image = load_image(texture, "texture")
        node = mat.node_tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        node.location = (-400, 200)
        mat.node_tree.links.new(node.outputs["Color"], bsdf.inputs["Base Color"])
    else:
        bsdf.inputs["Base Color"].default_value = (0.5, 0.5, 0.5, 1.0)
    return mat


def import_model(source: str | Path, extract_root: str | Path,
                 collection: bpy.types.Collection | None = None) -> tuple[bpy.types.Object, GsoModel]:
    """Import one GSO model (folder or zip; zips are extracted under ``extract_root``, the artist's
    data folder, so saved files keep their textures). Raises Parcel3DError naming the file on bad input."""
    model = load_model(source, extract_root)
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
