"""Damage in the GUI: the farm's damage pipeline (core/damage/steps.py) on the active box.

The box's input is what the farm would use: an imported GSO model is catalogued and its scaled
variants written with the farm's own functions into the output (release) folder, so a variant
object's damaged model is byte for byte the farm's for the same model, preset and seed. A box of
the artist's own is exported once to ``<output>/gui/sources/`` and damaged as it is.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from ..core import layout
from ..core.config.recipe import Recipe
from ..core.damage.drop import damage_item
from ..core.errors import Parcel3DError
from ..core.io.objio import read_obj
from .classify import model_name
from .gso_import import textured_material
from .mesh import new_mesh, object_mesh_uvs

PREVIEW_SUFFIX, DAMAGED_SUFFIX = "_drop", "_damaged"
ROLE = "parcel3d_damage"  # "preview" (the simulated result, not yet applied) or "applied"


def _variants_record(entry: dict, files: dict, release: Path, recipe: Recipe) -> dict:
    from ..core.catalog.variants import build_model_variants

    record, _ = build_model_variants(entry, files, Path(release) / layout.SCALED, recipe.seed,
                                     recipe.variants)
    return record


def _own_box(ob: bpy.types.Object, release: Path, recipe: Recipe) -> tuple[dict, dict]:
    """An artist's mesh, catalogued: its mesh (object frame) written as an OBJ under ``gui/sources``."""
    from ..core.catalog.entry import catalog_model
    from ..core.io.objio import write_obj

    name = model_name(ob)
    folder = Path(release) / "gui" / "sources" / name
    verts, tris, uvs, face_uvs = object_mesh_uvs(ob)
    write_obj(folder / "meshes" / "model.obj", verts, tris, uvs=uvs, face_uvs=face_uvs,
              header=f"{name}: exported by the Parcel3D add-on for damage")
    (folder / "metadata.pbtxt").write_text(f'name: "{name}"\n', encoding="utf-8")
    entry = catalog_model(folder, extract_root=Path(release) / layout.EXTRACTED, params=recipe.catalog.cuboid,
                          seed=recipe.seed)
    return entry, _unscaled_record(entry)


def _unscaled_record(entry: dict) -> dict:
    """A variants record holding one variant: the model's own mesh file, unscaled."""
    from ..core.io.hashing import sha256_file

    mesh = Path(entry["files"]["mesh"]["path"])
    return {"variants": [{"index": 0, "file": mesh.name, "factors": [1.0, 1.0, 1.0],
                          "extents_m": entry["obb"]["extents"]}],
            "texture": None, "outputs": {mesh.name: sha256_file(mesh)}, "obb": entry["obb"], "folder": str(mesh.parent)}


def damage_input(ob: bpy.types.Object, release: Path, recipe: Recipe, k: int = 0) -> dict:
    """The damage item (as ``farm damage`` builds it) for ``ob``: a variant object of an imported
    model (the farm's variant file), an imported model itself (its own file, unscaled), or any box
    (its mesh, exported)."""
    from ..core.catalog.entry import catalog_model

    source = ob.get("parcel3d_source")
    if source and Path(source).exists():
        entry = catalog_model(source, extract_root=Path(release) / layout.EXTRACTED, params=recipe.catalog.cuboid,
                              seed=recipe.seed)
        if "parcel3d_variant" in ob:
            files = {role: f["path"] for role, f in entry["files"].items()}
            record = _variants_record(entry, files, release, recipe)
            folder = Path(release) / layout.SCALED / entry["name"]
            return damage_item(entry["name"], k, entry["obb"], record, folder, int(ob["parcel3d_variant"]))
    else:
        entry = _own_box(ob, release, recipe)[0]
    record = _unscaled_record(entry)
    return damage_item(entry["name"], k, entry["obb"], record, record["folder"], 0)


def show_result(source: bpy.types.Object, folder: Path, record: dict) -> bpy.types.Object:
    """The damaged model of ``folder`` as ``<source>_drop``, in the source's place, with its material."""
    obj = read_obj(folder / "model.obj")
    name = source.name + PREVIEW_SUFFIX
    me = new_mesh(name, obj.vertices, obj.faces, obj.uvs, obj.face_uvs)
    materials = [m for m in source.data.materials if m is not None]
    if materials:
        for m in materials:
            me.materials.append(m)
    else:
        texture = next(iter(sorted(folder.glob("texture.*"))), None)
        me.materials.append(textured_material(name, texture))
    ob = bpy.data.objects.new(name, me)
    ob.matrix_world = Matrix(np.array(source.matrix_world).tolist())
    for collection in source.users_collection:
        collection.objects.link(ob)
    ob[ROLE] = "preview"
    ob["parcel3d_source_object"] = source.name
    ob["parcel3d_damage_folder"] = str(folder)
    ob["parcel3d_frame"] = int(record["frame"])
    ob["parcel3d_volume_ratio"] = float(record["volume_ratio"])
    ob["parcel3d_impact_face"] = record["impact"]["face"]
    ob["parcel3d_inlier_ratio"] = float(record["inlier_ratio"])
    ob["parcel3d_extents"] = [float(e) for e in record["extents_m"]]
    ob["parcel3d_model"] = record["model"]
    return ob


def apply_damage(preview: bpy.types.Object) -> bpy.types.Object:
    """Keep the simulated result: the very mesh and record the panel showed, as ``<source>_damaged``."""
    if preview.get(ROLE) != "preview":
        raise Parcel3DError(preview.name, "is not a simulated damage preview (run Simulate Impact first)")
    preview.name = preview.data.name = str(preview["parcel3d_source_object"]) + DAMAGED_SUFFIX
    preview[ROLE] = "applied"
    source = bpy.data.objects.get(str(preview["parcel3d_source_object"]))
    if source is not None:
        source.hide_set(True)
        source.hide_render = True
    return preview


def remove_previews(source: bpy.types.Object) -> None:
    """Earlier, unapplied previews of ``source`` (a new simulation replaces them)."""
    for ob in list(bpy.data.objects):
        if ob.get(ROLE) == "preview" and ob.get("parcel3d_source_object") == source.name:
            data = ob.data
            bpy.data.objects.remove(ob, do_unlink=True)
            if data.users == 0:
                bpy.data.meshes.remove(data)
