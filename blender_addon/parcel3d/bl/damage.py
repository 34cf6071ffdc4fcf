"""The drop simulation in Blender: cloth with a pressure-volume constraint onto a rigid ground.

Why cloth and not soft body: Blender's soft body without a goal collapses a closed box (volume
-> 0) at every stiffness tried, while cloth with ``use_pressure_volume`` keeps the enclosed
volume as a gas spring, so the shell buckles and creases like board and loses 10-25% volume on
impact. Collisions with the ground are reliable and 60 frames of a ~1,100-vertex box take < 1 s.
"""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Matrix

from .compat import new_material, new_world
from .mesh import evaluated_arrays, new_mesh, to_world


#: Stated, not inherited: the cloth's time step follows the scene's frame rate and gravity.
SIM_GRAVITY = (0.0, 0.0, -9.81)
#: The ground's collision shell (Blender's default, stated) and the cloth's collision distance: a
#: box rests this high above the ground plane.
GROUND_THICKNESS_M = 0.02
CLOTH_DISTANCE_MIN_M = 0.003


def _ground(scene: bpy.types.Scene, friction: float) -> bpy.types.Object:
    v = np.array([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], float)
    ob = bpy.data.objects.new("Parcel3D ground", new_mesh("Parcel3D ground", v, np.array([[0, 1, 2], [0, 2, 3]])))
    scene.collection.objects.link(ob)
    ob.modifiers.new("Collision", "COLLISION")
    ob.collision.cloth_friction = friction
    ob.collision.thickness_outer = GROUND_THICKNESS_M
    return ob


def setup_drop(box: bpy.types.Object, params: dict, rest_volume: float) -> bpy.types.ClothModifier:
    """Give ``box`` its start pose and a cloth modifier from the sampled ``params``."""
    lowest = float(np.min((np.array([v.co for v in box.data.vertices]) @ np.array(params["rotation"]).T)[:, 2]))
    m = np.eye(4)
    m[:3, :3] = params["rotation"]
    m[2, 3] = params["height_m"] - lowest
    box.matrix_world = Matrix(m.tolist())
    mod = box.modifiers.new("Parcel3D drop", "CLOTH")
    cs = mod.settings
    cs.quality = params["quality"]
    cs.mass = params["mass"]
    cs.tension_stiffness = cs.compression_stiffness = cs.shear_stiffness = params["stiffness"]
    cs.bending_stiffness = params["bending_stiffness"]
    cs.use_pressure = True
    cs.use_pressure_volume = True
    cs.target_volume = rest_volume
    cs.pressure_factor = params["pressure_factor"]
    cs.uniform_pressure_force = 0.0
    mod.collision_settings.distance_min = CLOTH_DISTANCE_MIN_M
    mod.point_cache.frame_start = 1
    mod.point_cache.frame_end = params["frames"]
    return mod


def _vertices_at(scene: bpy.types.Scene, ob: bpy.types.Object, frame: int) -> np.ndarray:
    """(n, 3) world coordinates of ``ob``'s evaluated mesh at ``frame`` of ``scene`` (steps the cloth)."""
    with bpy.context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
    return to_world(ob, evaluated_arrays(ob, depsgraph, triangles=False)["vertices"])


def drop_frames(template: np.ndarray, faces: np.ndarray, params: dict, rest_volume: float, fps: int):
    """Simulate the template (box frame, (n, 3)) and yield every frame's world vertices (n, 3), frame 1
    first: a drop, or for ``params["mechanism"]`` ``crush`` / ``impact`` the box resting on the ground
    pressed by a load or a tool (:mod:`parcel3d.bl.damage_press`).

    The simulation runs in a scene of its own (frame rate and gravity stated), removed afterwards,
    so the farm and an artist's open file simulate bit for bit the same and the file is left as it was.
    """
    from . import damage_press

    mechanism = params.get("mechanism", "drop")
    scene = bpy.data.scenes.new("Parcel3D drop")
    objects = []
    try:
        scene.render.fps, scene.render.fps_base = int(fps), 1.0
        scene.use_gravity, scene.gravity = True, SIM_GRAVITY
        scene.frame_start, scene.frame_end = 1, params["frames"]
        objects.append(_ground(scene, params["ground_friction"]))
        box = bpy.data.objects.new("Parcel3D drop", new_mesh("Parcel3D drop", template, faces))
        scene.collection.objects.link(box)
        objects.append(box)
        setup_drop(box, params, rest_volume)
        if mechanism == "crush":
            objects += damage_press.crush_colliders(scene, box, template, params)
        elif mechanism == "impact":
            objects += damage_press.impact_colliders(scene, box, template, params)
        for frame in range(1, params["frames"] + 1):
            yield _vertices_at(scene, box, frame)
    finally:
        for ob in objects:
            data, action = ob.data, ob.animation_data.action if ob.animation_data else None
            bpy.data.objects.remove(ob, do_unlink=True)
            if action is not None and action.users == 0:
                bpy.data.actions.remove(action)
            if data is not None and data.users == 0:
                bpy.data.meshes.remove(data)
        bpy.data.scenes.remove(scene)


def simulate_drop(template: np.ndarray, faces: np.ndarray, params: dict, rest_volume: float,
                  fps: int) -> list[np.ndarray]:
    """Every frame of :func:`drop_frames`."""
    return list(drop_frames(template, faces, params, rest_volume, fps))


def damage_steps(item: dict, *, out, preset: dict, settings, seed: int, preview: bool = False):
    """The damage pipeline (:func:`parcel3d.core.damage.steps.damage_steps`) with Blender's drop."""
    from ..core.damage import steps

    return steps.damage_steps(item, out=out, preset=preset, settings=settings, seed=seed, simulate=drop_frames,
                              render_preview=render_preview if preview else None)


def make_damaged(item: dict, **kw) -> dict:
    """:func:`damage_steps` to the end; the record written to ``damage.json``."""
    from ..core.damage.steps import run_to_end

    return run_to_end(damage_steps(item, **kw))


def render_preview(vertices: np.ndarray, faces: np.ndarray, path: str, size=(256, 192),
                   colors: np.ndarray | None = None) -> None:
    """A small Cycles picture of a damaged mesh (brown board, sun, three-quarter view); ``colors``
    ((n, 3) linear RGB per vertex), when given, paint the board (a stain, a hole's dark inside)."""
    from ..core.geometry.camera import look_at

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    v = np.asarray(vertices) - np.asarray(vertices).mean(axis=0)
    me = new_mesh("Damaged", v, faces)
    me.shade_flat()  # creases read better than smooth-shaded pillows
    mat = new_material("Board")
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (0.55, 0.38, 0.2, 1.0)
    if colors is not None:
        attr = me.color_attributes.new("board", "FLOAT_COLOR", "POINT")
        rgba = np.concatenate([np.asarray(colors, np.float32), np.ones((len(colors), 1), np.float32)], axis=1)
        attr.data.foreach_set("color", rgba.ravel())
        node = mat.node_tree.nodes.new("ShaderNodeAttribute")
        node.attribute_name = "board"
        mat.node_tree.links.new(node.outputs["Color"], bsdf.inputs["Base Color"])
    me.materials.append(mat)
    scene.collection.objects.link(bpy.data.objects.new("Damaged", me))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 4.0
    sun.rotation_euler = (0.6, 0.3, 0.8)
    scene.collection.objects.link(sun)
    scene.world = new_world("World")
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    r = float(np.linalg.norm(np.ptp(v, axis=0))) * 1.9  # the whole box in a 4:3 frame's 30-degree height
    cam.matrix_world = Matrix(look_at([r * math.cos(-1.0), r * math.sin(-1.0), r * 0.6], [0, 0, 0]).tolist())
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 8
    scene.cycles.seed = 0
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.filepath = str(path)
    for attr in dir(scene.render):
        if attr.startswith("use_stamp"):
            setattr(scene.render, attr, False)
    bpy.ops.render.render(write_still=True)
