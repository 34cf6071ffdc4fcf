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


def object_triangles(ob: bpy.types.Object, world: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Evaluated (modifiers applied) triangles of ``ob``: ((n, 3) float, (m, 3) int)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = ob.evaluated_get(depsgraph)
    me = evaluated.to_mesh()
    try:
        me.calc_loop_triangles()
        verts = np.empty(len(me.vertices) * 3, dtype=np.float64)
        me.vertices.foreach_get("co", verts)
        tris = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
        me.loop_triangles.foreach_get("vertices", tris)
    finally:
        evaluated.to_mesh_clear()
    verts = verts.reshape(-1, 3)
    if world:
        m = np.array(ob.matrix_world, dtype=np.float64)
        verts = verts @ m[:3, :3].T + m[:3, 3]
    return verts, tris.reshape(-1, 3)


def object_mesh_uvs(ob: bpy.types.Object) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Evaluated triangles of ``ob`` in its own frame with their UVs:
    ((n, 3) float vertices, (m, 3) int faces, (k, 2) float uvs or None, (m, 3) int face_uvs or None)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = ob.evaluated_get(depsgraph)
    me = evaluated.to_mesh()
    try:
        me.calc_loop_triangles()
        verts = np.empty(len(me.vertices) * 3, dtype=np.float64)
        me.vertices.foreach_get("co", verts)
        tris = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
        me.loop_triangles.foreach_get("vertices", tris)
        uvs = face_uvs = None
        if me.uv_layers.active is not None:
            uvs = np.empty(len(me.loops) * 2, dtype=np.float64)
            me.uv_layers.active.data.foreach_get("uv", uvs)
            face_uvs = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
            me.loop_triangles.foreach_get("loops", face_uvs)
            uvs, face_uvs = uvs.reshape(-1, 2), face_uvs.reshape(-1, 3)
    finally:
        evaluated.to_mesh_clear()
    return verts.reshape(-1, 3), tris.reshape(-1, 3), uvs, face_uvs
