"""Crush under load and local impact in Blender: the drop's cloth box resting on the ground, pressed
by an animated rigid collider (a plate, a weight, a rod, a fork tine or another box's corner).

The parameters come from :func:`parcel3d.core.damage.mechanisms.mechanism_parameters`: the loaded
or hit face is turned up, lengths are fractions of the box's edges (the box is simulated at the
reference size). The collider moves straight down, keyframed linearly, and then holds, so the
calm frames of the hold are the kept shape.
"""

from __future__ import annotations

import bpy
import numpy as np
import trimesh

from ..core.damage.mechanisms import face_normal, face_point
from .compat import fcurves
from .mesh import new_mesh

#: Gap between a collider and the face before it moves, as a fraction of the face's height.
START_GAP_REL = 0.08
#: Collision shell of the colliders (Blender's default 0.02 m would push the board from afar).
COLLIDER_THICKNESS_M = 0.002


def _settle_fall(params: dict) -> float:
    """How far the box falls from its start onto the ground's collision shell before the load or tool
    moves: the collider's travel includes it, so the asked compression or depth is what the box gets."""
    from .damage import CLOTH_DISTANCE_MIN_M, GROUND_THICKNESS_M

    return max(0.0, float(params["height_m"]) - GROUND_THICKNESS_M - CLOTH_DISTANCE_MIN_M)


def _collider(scene, name: str, vertices: np.ndarray, faces: np.ndarray, friction: float) -> bpy.types.Object:
    ob = bpy.data.objects.new(name, new_mesh(name, np.asarray(vertices, float), np.asarray(faces)))
    scene.collection.objects.link(ob)
    ob.modifiers.new("Collision", "COLLISION")
    ob.collision.cloth_friction = friction
    ob.collision.thickness_outer = COLLIDER_THICKNESS_M
    return ob


def _move_down(ob: bpy.types.Object, start_frame: int, end_frame: int, depth: float) -> None:
    """Keyframe ``ob`` from its place at ``start_frame`` to ``depth`` lower at ``end_frame``, linearly."""
    ob.location = (0.0, 0.0, 0.0)
    ob.keyframe_insert("location", frame=1)
    ob.keyframe_insert("location", frame=start_frame)
    ob.location = (0.0, 0.0, -float(depth))
    ob.keyframe_insert("location", frame=end_frame)
    action = ob.animation_data.action
    for fcurve in fcurves(action):
        for key in fcurve.keyframe_points:
            key.interpolation = "LINEAR"


def _face_frame(box: bpy.types.Object, template: np.ndarray):
    """The box's world matrix (4, 4) and its extents (3,) in its own frame."""
    m = np.array(box.matrix_world)
    return m, np.ptp(template, axis=0)


def _slab(extents, face: str, centre_uv, size_uv, lift: float, thickness: float) -> np.ndarray:
    """(8, 3) corners of a slab over ``face`` in the box frame: centred at ``centre_uv`` (fractions of
    the face's edges), ``size_uv`` wide, from ``lift`` to ``lift + thickness`` above the face."""
    n = face_normal(face)
    (u, v), (du, dv) = centre_uv, size_uv
    return np.asarray([face_point(face, u + a * du, v + b * dv, extents) + n * h
                       for a in (-0.5, 0.5) for b in (-0.5, 0.5) for h in (lift, lift + thickness)])


def _to_world(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ m[:3, :3].T + m[:3, 3]


def crush_colliders(scene, box, template: np.ndarray, params: dict) -> list:
    """A plate over the whole loaded face, or a weight over part of it, pressing it down by
    ``compression`` of the box's height there and holding."""
    m, e = _face_frame(box, template)
    face = params["face"]
    height = e["xyz".index(face[1])]
    gap = START_GAP_REL * height
    slab = _slab(e, face, params["offset"], [params["footprint"]] * 2, gap, 0.25 * height)
    hull = trimesh.convex.convex_hull(_to_world(m, slab))
    plate = _collider(scene, "Parcel3D load", hull.vertices, hull.faces, params["ground_friction"])
    refine = int(params.get("time_refine", 1))
    start = 1 + (params["settle_frames"] - 1) * refine  # the same moment at any time step
    travel = _settle_fall(params) + gap + params["compression"] * height
    _move_down(plate, start, start + params["approach_frames"] * refine, travel)
    return [plate]


def _tool_mesh(tool: str, size: float, length: float, cell: float) -> trimesh.Trimesh:
    """A tool pointing down (-Z), its tip at the origin: a rod (radius ``size``), a fork tine (a blade
    8 x 1.5 ``size`` in section) or another box's corner (a cube of edge 6 ``size``, corner first).

    Every tip is blunt to at least two template cells (``cell``) across: a sharper one slips between
    the cloth's vertices and passes through the board without denting it.
    """
    if tool == "rod":
        mesh = trimesh.creation.cylinder(radius=max(size, cell), height=length, sections=24)
        mesh.apply_translation([0, 0, length / 2])
    elif tool == "tine":
        mesh = trimesh.creation.box(extents=[max(8 * size, 4 * cell), max(1.5 * size, 2 * cell), length])
        mesh.apply_translation([0, 0, length / 2])
    else:
        cube = trimesh.creation.box(extents=[max(6 * size, 6 * cell)] * 3)
        # a body diagonal along Z, the lowest corner cut off by a plane across the diagonal: a cut at
        # d from the corner (d along the diagonal) leaves an equilateral face of inradius d / sqrt(2);
        # the cube is convex, so the cut solid is the hull of the other corners and the three cuts
        v = trimesh.transform_points(cube.vertices, trimesh.geometry.align_vectors([1, 1, 1], [0, 0, 1]))
        low = int(np.argmin(v[:, 2]))
        d = np.sqrt(2) * cell
        cuts = []
        for j in range(len(v)):
            edge = v[j] - v[low]
            if j != low and np.isclose(np.linalg.norm(edge), np.ptp(cube.vertices[:, 0])):  # the corner's 3 edges
                cuts.append(v[low] + edge * (d / edge[2]))
        mesh = trimesh.convex.convex_hull(np.vstack([np.delete(v, low, axis=0), cuts]))
        mesh.apply_translation([0, 0, -mesh.vertices[:, 2].min()])
    return mesh


def impact_colliders(scene, box, template: np.ndarray, params: dict) -> list:
    """A tool above the asked point of the hit face, moving down over ``approach_frames`` until it
    is ``depth_rel`` of the box's shortest edge inside, then holding. Slowly: the cloth has no
    plasticity, so speed would only let the tool tunnel through the board between sub-steps."""
    m, e = _face_frame(box, template)
    face = params["face"]
    height = e["xyz".index(face[1])]
    longest = float(e.max())
    gap = START_GAP_REL * height
    # the asked point at the simulated size (point_box_m is the same point at the true size)
    point = face_point(face, params["offset"][0], params["offset"][1], e)
    tip = _to_world(m, point[None])[0] + [0.0, 0.0, gap]
    cell = longest / int(params["cells_longest"])
    tool = _tool_mesh(params["tool"], params["size_rel"] * longest, 0.5 * longest, cell)
    ob = _collider(scene, "Parcel3D tool", tool.vertices + tip, tool.faces, params["ground_friction"])
    travel = _settle_fall(params) + gap + params["depth_rel"] * float(e.min())
    refine = int(params.get("time_refine", 1))
    start = 1 + (params["settle_frames"] - 1) * refine  # the same moment at any time step
    _move_down(ob, start, start + params["approach_frames"] * refine, travel)
    return [ob]
