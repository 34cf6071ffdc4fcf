"""numpy arrays <-> Blender meshes."""

from __future__ import annotations

import bpy
import numpy as np


def new_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray | None = None,
             face_uvs: np.ndarray | None = None) -> bpy.types.Mesh:
    """A Blender mesh from (n, 3) float vertices and (m, 3) int faces, with optional UVs."""
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int32)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(vertices))
    me.vertices.foreach_set("co", vertices.ravel())
    me.loops.add(faces.size)
    me.loops.foreach_set("vertex_index", faces.ravel())
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    if uvs is not None and face_uvs is not None and len(uvs):
        layer = me.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", np.asarray(uvs, np.float32)[np.asarray(face_uvs)].ravel())
    me.update()
    me.validate(clean_customdata=False)
    return me


def evaluated_arrays(ob: bpy.types.Object, depsgraph=None, *, triangles: bool = True, uvs: bool = False) -> dict:
    """The evaluated (modifiers, simulation) mesh of ``ob`` as arrays in its own frame: ``vertices``
    (n, 3) float; with ``triangles``, ``faces`` (m, 3) int; with ``uvs``, ``uvs`` (k, 2) float and
    ``face_uvs`` (m, 3) int, or None without a UV layer. The one reader of evaluated meshes."""
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    evaluated = ob.evaluated_get(depsgraph)
    me = evaluated.to_mesh()
    out: dict = {}
    try:
        verts = np.empty(len(me.vertices) * 3, dtype=np.float64)
        me.vertices.foreach_get("co", verts)
        out["vertices"] = verts.reshape(-1, 3)
        if triangles or uvs:
            me.calc_loop_triangles()
            tris = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
            me.loop_triangles.foreach_get("vertices", tris)
            out["faces"] = tris.reshape(-1, 3)
        if uvs:
            out["uvs"] = out["face_uvs"] = None
            if me.uv_layers.active is not None:
                coords = np.empty(len(me.loops) * 2, dtype=np.float64)
                me.uv_layers.active.data.foreach_get("uv", coords)
                loops = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
                me.loop_triangles.foreach_get("loops", loops)
                out["uvs"], out["face_uvs"] = coords.reshape(-1, 2), loops.reshape(-1, 3)
    finally:
        evaluated.to_mesh_clear()
    return out


def to_world(ob: bpy.types.Object, vertices: np.ndarray) -> np.ndarray:
    """(n, 3) object-frame vertices of ``ob`` in world coordinates."""
    m = np.array(ob.matrix_world, dtype=np.float64)
    return vertices @ m[:3, :3].T + m[:3, 3]


def object_triangles(ob: bpy.types.Object, world: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Evaluated (modifiers applied) triangles of ``ob``: ((n, 3) float, (m, 3) int)."""
    mesh = evaluated_arrays(ob)
    return (to_world(ob, mesh["vertices"]) if world else mesh["vertices"]), mesh["faces"]


def object_mesh_uvs(ob: bpy.types.Object) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Evaluated triangles of ``ob`` in its own frame with their UVs:
    ((n, 3) float vertices, (m, 3) int faces, (k, 2) float uvs or None, (m, 3) int face_uvs or None)."""
    mesh = evaluated_arrays(ob, uvs=True)
    return mesh["vertices"], mesh["faces"], mesh["uvs"], mesh["face_uvs"]
