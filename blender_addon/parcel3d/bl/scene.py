"""Build a Blender scene from a scene spec: objects, materials, world, camera, render settings.

Everything comes from the spec; nothing here draws random numbers.
"""

from __future__ import annotations

import math
import os
from collections import OrderedDict
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from ..core.config.recipe import RenderSettings
from ..core.envmaps import sky as procedural_sky
from ..core.errors import Parcel3DError
from ..core.io.objio import read_obj
from ..core.assets.spec_files import SceneFiles
from . import devices
from .compat import new_world
from .gso_import import textured_material
from .mesh import new_mesh

FULL_LAYER, TARGET_LAYER = "Full", "Target"
DISTRACTORS, FLOOR = "Distractors", "Floor"


#: Environment maps stay loaded between the scenes of one worker, up to this many MiB of decoded
#: pixels (an 8192x4096 float map is 512 MiB); 0 turns the cache off. Env: PARCEL3D_ENVMAP_CACHE_MIB.
ENVMAP_CACHE_MIB = RenderSettings().envmap_cache_mib  # the recipe's render.envmap_cache_mib default
#: Width of the world's importance map for environment maps (Cycles' manual setting; height = width / 2).
ENVMAP_IMPORTANCE_RES = 1024
_PRISTINE = "Parcel3D pristine scene"  # an untouched copy of the factory scene, the template of every scene
_UI_DATA = ("window_managers", "workspaces", "screens")
_ENVMAPS: OrderedDict[str, dict] = OrderedDict()  # resolved path -> {"key", "image", "mib"}, least recent first


def envmap_cache_mib() -> float:
    try:
        return float(os.environ.get("PARCEL3D_ENVMAP_CACHE_MIB", ENVMAP_CACHE_MIB))
    except ValueError:
        return ENVMAP_CACHE_MIB


def _hard_reset() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.data.orphans_purge(do_local_ids=True, do_linked_ids=True, do_recursive=True)
    _ENVMAPS.clear()
    if envmap_cache_mib() > 0:
        pristine = bpy.context.scene.copy()
        pristine.name = _PRISTINE
        pristine.use_fake_user = True


def reset() -> None:
    """Empty factory scene and no orphan data: each scene starts from the same state.

    Environment maps loaded by earlier scenes are kept (see :data:`ENVMAP_CACHE_MIB`): then,
    instead of re-reading the factory file, every datablock except those images is removed
    and the new scene is a copy of a factory scene kept untouched since the last factory
    reset, so it has the factory settings, and a spec renders the same pixels either way.
    """
    pristine = bpy.data.scenes.get(_PRISTINE)
    kept = [bpy.data.images.get(e["image"]) for e in _ENVMAPS.values()]
    if pristine is None or not any(kept) or envmap_cache_mib() <= 0:
        _hard_reset()
        return
    scene = pristine.copy()
    bpy.context.window.scene = scene
    keep = {pristine.name_full, scene.name_full, *(i.name_full for i in kept if i is not None)}
    doomed = []
    for attr in dir(bpy.data):
        coll = getattr(bpy.data, attr, None)
        if attr in _UI_DATA or not isinstance(coll, bpy.types.bpy_prop_collection):
            continue
        doomed += [i for i in coll if isinstance(i, bpy.types.ID) and i.name_full not in keep]
    bpy.data.batch_remove(doomed)
    scene.name = "Scene"
    scene.use_fake_user = True  # a window's scene may count no user: keep it through the purge
    bpy.data.orphans_purge(do_local_ids=True, do_linked_ids=True, do_recursive=True)
    scene.use_fake_user = False
    for path in [p for p, e in _ENVMAPS.items() if e["image"] not in bpy.data.images]:
        del _ENVMAPS[path]


def cached_envmaps() -> list[str]:
    """Paths of the environment maps this session keeps loaded, least recently used first."""
    return list(_ENVMAPS)


def _file_key(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


def load_envmap(path: Path, cache: bool = True) -> bpy.types.Image:
    """The environment map at ``path``; a broken file raises a one-line :class:`Parcel3DError` naming it.

    ``cache`` (the farm): decoded once per session while it fits :data:`ENVMAP_CACHE_MIB` and its
    file's size and modification time are unchanged. Without (the GUI), an image of the open file
    with that path is reused and nothing is kept beyond the scene that uses it.
    """
    path = Path(path)
    if not cache or envmap_cache_mib() <= 0:
        try:
            image = bpy.data.images.load(str(path), check_existing=True)
            image.update()
            if not image.has_data:
                raise RuntimeError("no image data")
        except RuntimeError as exc:
            raise Parcel3DError(path, f"cannot load environment map: {exc}") from None
        return image
    real = os.path.realpath(path)
    try:
        key = _file_key(path)
    except OSError as exc:
        raise Parcel3DError(path, f"cannot load environment map: {exc.strerror or exc}") from None
    entry = _ENVMAPS.get(real)
    if entry is not None and entry["key"] == key and entry["image"] in bpy.data.images:
        _ENVMAPS.move_to_end(real)
        return bpy.data.images[entry["image"]]
    if entry is not None:  # the file changed: drop the stale copy
        del _ENVMAPS[real]
        if entry["image"] in bpy.data.images:
            bpy.data.images.remove(bpy.data.images[entry["image"]])
    try:
        image = bpy.data.images.load(str(path), check_existing=False)
        image.update()  # decode now, so a broken file fails here, naming itself
        if not image.has_data:
            raise RuntimeError("no image data")
    except RuntimeError as exc:
        raise Parcel3DError(path, f"cannot load environment map: {exc}") from None
    w, h = image.size
    image.use_fake_user = True
    # Blender drops a file image's decoded pixels after each render and decodes the file again for
    # the next one (~2-4 s for 8k); a packed image keeps them (the packed file bytes cost its size).
    image.pack()
    _ENVMAPS[real] = {"key": key, "image": image.name, "mib": w * h * image.channels * (4 if image.is_float else 1) / 2**20}
    while len(_ENVMAPS) > 1 and sum(e["mib"] for e in _ENVMAPS.values()) > envmap_cache_mib():
        _, old = _ENVMAPS.popitem(last=False)  # least recently used; never the one just loaded
        if old["image"] in bpy.data.images:
            bpy.data.images.remove(bpy.data.images[old["image"]])
    return image


def new_scene(name: str) -> bpy.types.Scene:
    """An empty scene (no objects, default settings) for building a spec beside the user's work."""
    return bpy.data.scenes.new(name)


def remove_scene(scene: bpy.types.Scene) -> None:
    """Delete ``scene`` with the objects, meshes, materials, images and world that only it used."""
    objects = list(scene.objects)
    world = scene.world
    for ob in objects:
        data, kind = ob.data, ob.type
        materials = list(getattr(data, "materials", []) or [])
        bpy.data.objects.remove(ob, do_unlink=True)
        if data is not None and data.users == 0:
            getattr(bpy.data, {"MESH": "meshes", "CAMERA": "cameras", "LIGHT": "lights"}[kind]).remove(data)
        for mat in materials:
            if mat is not None and mat.users == 0:
                images = [n.image for n in mat.node_tree.nodes if n.type == "TEX_IMAGE" and n.image]
                bpy.data.materials.remove(mat)
                for image in images:
                    if image.users == 0:
                        bpy.data.images.remove(image)
    for child in list(scene.collection.children):
        bpy.data.collections.remove(child)
    bpy.data.scenes.remove(scene)
    if world is not None and world.users == 0:
        bpy.data.worlds.remove(world)


def image_from_pixels(name: str, pixels: np.ndarray) -> bpy.types.Image:
    """A Blender image holding (h, w, 3|4) uint8 sRGB(A) ``pixels`` (top row first)."""
    h, w = pixels.shape[:2]
    alpha = pixels.shape[2] == 4
    image = bpy.data.images.new(name, w, h, alpha=alpha)
    rgba = pixels[::-1].astype(np.float32) / 255.0
    if not alpha:
        rgba = np.concatenate([rgba, np.ones((h, w, 1), np.float32)], axis=-1)
    image.pixels.foreach_set(rgba.ravel())
    image.update()
    return image


_PAINTED: dict[str, np.ndarray] = {}  # the last spec's painted texture: occlusion re-renders reuse it


def target_image(spec: dict, files: SceneFiles) -> bpy.types.Image | None:
    """The target's painted texture (cardboard, decals, filled islands) when the spec asks for one."""
    if not spec["texture"]["compose"]:
        return None
    from ..core.look.parcel import compose

    key = spec["hash"]
    if key not in _PAINTED:
        _PAINTED.clear()
        _PAINTED[key] = compose(spec, files)
    return image_from_pixels("Target texture", _PAINTED[key])


def add_mesh_object(name: str, mesh_path, texture, matrix, pass_index: int,
                    collection: bpy.types.Collection, image: bpy.types.Image | None = None,
                    role: str | None = None) -> bpy.types.Object:
    """A mesh object from an OBJ file with its texture; ``role`` (target, distractor) is stored on
    the object so operators find it whatever Blender names it."""
    obj = read_obj(mesh_path)
    me = new_mesh(name, obj.vertices, obj.faces, obj.uvs, obj.face_uvs)
    me.materials.append(textured_material(name, Path(texture) if texture else None, image))
    for poly in me.polygons:
        poly.use_smooth = False
    ob = bpy.data.objects.new(name, me)
    ob.matrix_world = Matrix(matrix)
    ob.pass_index = pass_index
    if role:
        ob["parcel3d_role"] = role
    collection.objects.link(ob)
    return ob


def _world(spec_env: dict, scene: bpy.types.Scene, envmap: Path | None, cache_maps: bool = False) -> None:
    world = new_world("Parcel3D world")
    scene.world = world
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
    bg.inputs["Strength"].default_value = float(spec_env["strength"])
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(spec_env["rotation_deg"]))
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    if spec_env["kind"] == "map":
        image = load_envmap(envmap, cache=cache_maps)  # a broken file fails here, naming itself
        # Cycles' "automatic" importance map takes the map's own resolution: 33 s per render for an
        # 8192x4096 map (6 s even for a tiny one); a fixed map is ~0.1-0.5 s and, being importance
        # sampling only, changes the noise, not what converges.
        world.cycles.sampling_method = "MANUAL"
        world.cycles.sample_map_resolution = ENVMAP_IMPORTANCE_RES
        env = nt.nodes.new("ShaderNodeTexEnvironment")
        env.image = image
        nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
        nt.links.new(env.outputs["Color"], bg.inputs["Color"])
        return
    # Procedural studio sky: a vertical gradient plus a sun for shadows. A smooth sky needs only a
    # coarse importance map; Cycles' default (1024) costs ~0.5 s per view layer and render.
    world.cycles.sampling_method = "MANUAL"
    world.cycles.sample_map_resolution = 256
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    nt.links.new(mapping.outputs["Vector"], sep.inputs["Vector"])
    nt.links.new(sep.outputs["Z"], ramp.inputs["Fac"])
    for element, (position, colour) in zip(ramp.color_ramp.elements, procedural_sky.SKY_RAMP):
        element.position = position
        element.color = (*colour, 1.0)
    nt.links.new(ramp.outputs["Color"], bg.inputs["Color"])
    sun_data = bpy.data.lights.new("Sun", "SUN")
    sun_data.energy = procedural_sky.SUN_IRRADIANCE * float(spec_env["strength"])
    sun_data.angle = math.radians(procedural_sky.SUN_ANGLE_DEG)
    sun = bpy.data.objects.new("Sun", sun_data)
    el, az = math.radians(spec_env["sun_elevation_deg"]), math.radians(spec_env["sun_azimuth_deg"])
    sun.rotation_euler = (math.pi / 2 - el, 0.0, az + math.pi / 2)
    scene.collection.objects.link(sun)


def _camera(spec: dict, scene: bpy.types.Scene) -> bpy.types.Object:
    cam_spec, fx = spec["camera"], spec["effects"]
    data = bpy.data.cameras.new("Camera")
    data.lens = float(cam_spec["focal_mm"])
    data.sensor_width = float(cam_spec["sensor_mm"])
    data.sensor_fit = "HORIZONTAL"
    data.clip_start, data.clip_end = 0.01, 1000.0
    if fx["dof"]:
        data.dof.use_dof = True
        data.dof.focus_distance = float(fx["dof"]["focus_m"])
        data.dof.aperture_fstop = float(fx["dof"]["fstop"])
    cam = bpy.data.objects.new("Camera", data)
    cam.matrix_world = Matrix(cam_spec["matrix"])
    scene.collection.objects.link(cam)
    scene.camera = cam
    if fx["motion"]:
        # The shutter opens at frame 1 and closes at frame 2: the camera slides by ``motion``.
        start = np.array(cam_spec["matrix"])[:3, 3]
        prefs = bpy.context.preferences.edit
        previous, prefs.keyframe_new_interpolation_type = prefs.keyframe_new_interpolation_type, "LINEAR"
        try:
            for frame, pos in ((0, start - np.asarray(fx["motion"])), (2, start + np.asarray(fx["motion"]))):
                cam.location = pos.tolist()
                cam.keyframe_insert("location", frame=frame)
        finally:
            prefs.keyframe_new_interpolation_type = previous
        scene.frame_set(1)
        scene.render.use_motion_blur = True
        scene.render.motion_blur_shutter = 1.0
    return cam


def _floor(collection: bpy.types.Collection) -> None:
    size = 50.0
    v = np.array([[-size, -size, 0], [size, -size, 0], [size, size, 0], [-size, size, 0]], float)
    me = new_mesh("Floor", v, np.array([[0, 1, 2], [0, 2, 3]]))
    ob = bpy.data.objects.new("Floor", me)
    ob.is_shadow_catcher = True
    ob.pass_index = 0
    collection.objects.link(ob)


def _render_settings(spec: dict, scene: bpy.types.Scene) -> None:
    r = spec["render"]
    scene.render.engine = "CYCLES"
    devices.apply(scene)  # CPU unless render.device asks for a GPU (bl/devices.py)
    scene.cycles.samples = int(r["samples"])
    scene.cycles.seed = int(r["seed"])
    scene.cycles.use_animated_seed = False
    scene.cycles.use_adaptive_sampling = r["adaptive_threshold"] > 0
    if r["adaptive_threshold"] > 0:
        scene.cycles.adaptive_threshold = float(r["adaptive_threshold"])
    # Stated, not inherited: a scene made with bpy.data.scenes.new (the GUI) has other defaults than
    # the factory scene (the farm), and the sampling pattern changes every pixel's noise.
    scene.cycles.sampling_pattern = "TABULATED_SOBOL"
    scene.render.use_simplify = False
    scene.render.use_border = False
    scene.view_settings.use_curve_mapping = False
    scene.view_settings.use_white_balance = False
    scene.cycles.use_denoising = bool(r["denoise"])
    if r["denoise"]:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    # Threads never change pixels; the farm splits cores between workers through the environment.
    threads = int(r["threads"]) or int(os.environ.get("PARCEL3D_THREADS", "0") or 0)
    scene.render.threads_mode = "FIXED" if threads else "AUTO"
    if threads:
        scene.render.threads = threads
    scene.render.resolution_x, scene.render.resolution_y = int(r["width"]), int(r["height"])
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    # No dates, render times or host names in the files: same spec, same bytes.
    for attr in dir(scene.render):
        if attr.startswith("use_stamp"):
            setattr(scene.render, attr, False)
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = float(spec["effects"]["exposure"])
    scene.view_settings.gamma = 1.0
    scene.display_settings.display_device = "sRGB"
    scene.sequencer_colorspace_settings.name = "sRGB"


def _view_layers(scene: bpy.types.Scene) -> None:
    full = scene.view_layers[0]
    full.name = FULL_LAYER
    target = scene.view_layers.new(TARGET_LAYER)
    for layer in (full, target):
        layer.use_pass_z = True
        layer.use_pass_object_index = True
    # The target alone, one sample: its unoccluded silhouette for the visibility fraction. Only its
    # object ids are read, so its colour is never denoised (OIDN on it would cost as much as on the
    # image).
    target.samples = 1
    target.cycles.use_denoising = False
    for name in (DISTRACTORS, FLOOR):
        if name in target.layer_collection.children:
            target.layer_collection.children[name].exclude = True


def build_scene(spec: dict, files: SceneFiles, *, exclude_distractors: tuple[int, ...] = (),
                scene: bpy.types.Scene | None = None) -> dict:
    """Build ``spec`` from its resolved ``files`` and return its objects.

    Without ``scene`` the session is reset to an empty factory file first (the farm); with one
    (an empty scene, see :func:`new_scene`) the spec is built into it and the rest of the open
    file is left alone (the GUI). Both give the same pixels.
    """
    farm = scene is None
    if farm:
        reset()
        scene = bpy.context.scene
    root = scene.collection
    distractors = bpy.data.collections.new(DISTRACTORS)
    root.children.link(distractors)
    floor = bpy.data.collections.new(FLOOR)
    root.children.link(floor)
    t = spec["target"]
    target = add_mesh_object("Target", files.target_mesh, files.target_texture, t["matrix"], t["instance_id"], root,
                             image=target_image(spec, files), role="target")
    others = [add_mesh_object(f"Distractor_{d['instance_id']}", mesh, texture, d["matrix"], d["instance_id"],
                              distractors, role="distractor")
              for d, (mesh, texture) in zip(spec["distractors"], files.distractors)
              if d["instance_id"] not in exclude_distractors]
    if spec["effects"]["floor"]:
        _floor(floor)
    _world(spec["environment"], scene, files.envmap, cache_maps=farm)
    camera = _camera(spec, scene)
    _render_settings(spec, scene)
    _view_layers(scene)
    return {"target": target, "distractors": others, "camera": camera}
