"""The studio sky (no env maps): its exposure bound against an independent integral, the planned
strengths against the bound, and Blender's rendering of the sky against the model of it."""

import math

import numpy as np
import pytest
from conftest import planner, tiny_manifest

from farm.stages.plan import plan_specs
from parcel3d.core.envmaps import sky


@pytest.mark.parametrize("elevation_deg", [25.0, 47.5, 70.0])
def test_white_radiance_equals_an_independent_integral(elevation_deg):
    """The same quantity by a midpoint rule in spherical coordinates (not the module's Fibonacci sum)."""
    el = math.radians(elevation_deg)
    normal = np.array([math.cos(el), 0.0, math.sin(el)])
    n_theta, n_phi = 1500, 3000
    theta = (np.arange(n_theta) + 0.5) * math.pi / n_theta
    phi = (np.arange(n_phi) + 0.5) * 2.0 * math.pi / n_phi
    t, p = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    weight = np.clip(d @ normal, 0.0, None) * np.sin(t) * (math.pi / n_theta) * (2.0 * math.pi / n_phi)
    (p0, c0), (p1, c1) = sky.SKY_RAMP
    irradiance = [float((np.interp(d[..., 2], [p0, p1], [c0[c], c1[c]]) * weight).sum()) for c in range(3)]
    want = max((e + sky.SUN_IRRADIANCE) / math.pi for e in irradiance)
    assert sky.white_radiance(elevation_deg) == pytest.approx(want, rel=5e-3)


def test_planned_studio_skies_keep_a_white_face_below_white(planned, demo_recipe):
    m = tiny_manifest(demo_recipe)
    m = m.with_values({"scenes.per_group": 40, "scenes.damaged_fraction": 0.0})
    specs = plan_specs(planner(planned, m))
    envs = [s["environment"] for s in specs]
    assert len(envs) >= 200 and all(e["kind"] == "procedural" for e in envs)
    worst = [sky.WHITE_ALBEDO * sky.white_radiance(e["sun_elevation_deg"]) * e["strength"] for e in envs]
    assert max(worst) <= sky.SURFACE_WHITE + 1e-6
    strengths = np.array([e["strength"] for e in envs])
    assert strengths.max() / strengths.min() > 2.0  # the preset's variation survives the bound (0.6-1.6)


def test_blender_lights_a_white_patch_as_the_model_says(blender, tmp_path):
    """A diffuse patch of albedo WHITE_ALBEDO turned to the sun, seen head-on by an orthographic
    camera: its linear value is WHITE_ALBEDO * white_radiance * strength."""
    bpy = blender
    from mathutils import Vector

    from parcel3d.bl.compat import new_material, set_output_format
    from parcel3d.bl.scene import _world
    from parcel3d.core.io import exr

    elevation, strength = 40.0, 0.5
    scene = bpy.context.scene
    _world({"kind": "procedural", "strength": strength, "rotation_deg": 30.0, "sun_elevation_deg": elevation,
            "sun_azimuth_deg": 120.0}, scene, None)
    bpy.context.view_layer.update()
    sun = next(ob for ob in scene.objects if ob.type == "LIGHT")
    to_sun = (sun.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))).normalized()
    assert math.degrees(math.asin(to_sun.z)) == pytest.approx(elevation, abs=1e-4)  # the spec's elevation

    bpy.ops.mesh.primitive_plane_add(size=2.0)
    patch = bpy.context.active_object
    patch.rotation_euler = to_sun.to_track_quat("Z", "Y").to_euler()
    mat = new_material("white")
    nt = mat.node_tree
    nt.nodes.clear()
    diffuse, out = nt.nodes.new("ShaderNodeBsdfDiffuse"), nt.nodes.new("ShaderNodeOutputMaterial")
    diffuse.inputs["Color"].default_value = (sky.WHITE_ALBEDO,) * 3 + (1.0,)
    nt.links.new(diffuse.outputs["BSDF"], out.inputs["Surface"])
    patch.data.materials.append(mat)

    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = 0.5
    cam = bpy.data.objects.new("cam", cam_data)
    cam.location = to_sun * 3.0
    cam.rotation_euler = to_sun.to_track_quat("Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 64
    scene.cycles.use_denoising = False
    scene.cycles.seed = 1
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    set_output_format(scene.render.image_settings, "OPEN_EXR", "IMAGE")
    scene.render.filepath = str(tmp_path / "patch.exr")
    bpy.ops.render.render(write_still=True)

    channels = exr.read_channels(tmp_path / "patch.exr")
    rgb = np.asarray(channels.get("RGBA", channels.get("RGB")))[..., :3] if "R" not in channels else \
        np.stack([channels[c] for c in ("R", "G", "B")], axis=-1)
    measured = float(rgb.reshape(-1, 3).mean(axis=0).max())
    want = sky.WHITE_ALBEDO * sky.white_radiance(elevation) * strength
    assert measured == pytest.approx(want, rel=0.02)
