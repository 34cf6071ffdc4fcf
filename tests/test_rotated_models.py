"""Sample-pack boxes whose mesh frame is rotated against their box axes (as real scans are), end to end.

The oracle is the rotation written in ``assets/sample_pack/products.json``, not anything the pipeline
computed: the catalog's OBB, the variants' scale axes and the annotation's R_cam must follow it, the
3D box we project ourselves must bound the mask tightly (an axis-aligned box would not), and a
trimesh ray cast of the GT mesh must give depth.exr.
"""

import copy
import json

import numpy as np
import pytest
from conftest import copy_release, planner, rehash, resolved, tiny_manifest
from PIL import Image
from raycast_oracle import ray_cast_z

from farm.tools.samplepack import load_products, rotation_zyx
from parcel3d.core.io import exr
from parcel3d.core.geometry.camera import world_to_omni
from parcel3d.core.io.objio import read_obj

pytestmark = pytest.mark.blender

ROTATED = {p["name"]: p for p in load_products() if p.get("rotate_deg")}
COS_HALF_DEGREE = np.cos(np.radians(0.5))
TIGHT_PX = 1.5          # projected box vs mask extent (the boxes' edges are rounded by 2-3 mm)
AXIS_ALIGNED_PX = 3.0   # an axis-aligned box of the same mesh is at least this much too large somewhere


def authored_axes(product) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) box axes (columns) in the OBJ's Z-up frame and (3,) their extents, from the recipe alone."""
    sx, sy, sz = product["size"]  # built Y-up, written Z-up as (x, -z, y)
    return rotation_zyx(product["rotate_deg"]), np.array([sx, sz, sy])


def _match(axes: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """For each column of ``axes``, the index of the ``reference`` column it is parallel to (within 0.5 deg)."""
    dots = np.abs(axes.T @ reference)
    assert (dots.max(axis=1) > COS_HALF_DEGREE).all(), np.degrees(np.arccos(np.clip(dots.max(axis=1), 0, 1)))
    return dots.argmax(axis=1)


def test_the_pack_has_rotated_boxes_and_the_catalog_finds_their_axes(sample_catalog, sample_pack):
    assert set(ROTATED) == {"Kornblume_Muesli_750g", "Brightwave_Speaker_Box"}
    models = {m["name"]: m for m in sample_catalog[1]["models"]}
    for name, product in ROTATED.items():
        m = models[name]
        assert m["class"] == "picked"
        axes, extents = authored_axes(product)
        obb = np.asarray(m["obb"]["transform"])[:3, :3]
        j = _match(obb, axes)
        assert sorted(j) == [0, 1, 2]
        assert np.allclose(np.asarray(m["obb"]["extents"]), extents[j], atol=1e-4)
        # and the mesh really is rotated in its file: its axis-aligned box is much larger than its OBB
        v = read_obj(sample_pack / m["files"]["mesh"]["path"].removeprefix("gso:")).vertices
        assert np.prod(np.ptp(v, axis=0)) > 1.2 * np.prod(extents)


@pytest.fixture(scope="module")
def rotated_scenes(planned, demo_recipe, tmp_path_factory):
    """One scene per rotated model, 320x240, no distractors: the mask is the whole silhouette."""
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    from farm.stages.plan import plan_specs
    from parcel3d.bl.render import render_spec

    manifest = tiny_manifest(demo_recipe, width=320, height=240, samples=2, denoise=False)
    manifest = manifest.with_values({"scenes.per_group": 8, "scenes.damaged_fraction": 0.0})  # planning is cheap; renders are two
    out = copy_release(planned, tmp_path_factory.mktemp("rotated") / "release")
    first = {}
    for spec in plan_specs(planner(out, manifest)):
        first.setdefault(spec["target"]["model"], spec)
    scenes = []
    for name in sorted(ROTATED):
        spec = rehash({**copy.deepcopy(first[name]), "distractors": []})
        rec, _ = render_spec(spec, out)
        scenes.append((spec, rec, out / rec["image"]["file_path"].rsplit("/", 1)[0]))
    assert sorted(s["target"]["model"] for s, _, _ in scenes) == sorted(ROTATED)
    return out, scenes


def test_variants_scale_along_the_authored_axes(rotated_scenes, sample_variants):
    _, scenes = rotated_scenes
    for spec, _, _ in scenes:
        name = spec["target"]["model"]
        record = json.loads((sample_variants / name / "variants.json").read_text())
        variant = next(v for v in record["variants"] if v["index"] == spec["target"]["variant"])
        axes, extents = authored_axes(ROTATED[name])
        j = _match(np.asarray(record["obb"]["transform"])[:3, :3], axes)
        v = read_obj(sample_variants / name / variant["file"]).vertices
        along = np.ptp(v @ axes, axis=0)  # the variant's extent along each authored axis
        assert np.allclose(along[j], extents[j] * np.asarray(variant["factors"]), atol=2e-4)
        assert np.allclose(along[j], variant["extents_m"], atol=2e-4)


def test_annotation_box_follows_the_authored_rotation_and_bounds_the_mask(rotated_scenes):
    out, scenes = rotated_scenes
    for spec, rec, folder in scenes:
        ann, image = rec["annotations"][0], rec["image"]
        R_w2c, t = world_to_omni(np.asarray(spec["camera"]["matrix"]))
        R_world = R_w2c.T @ np.asarray(ann["R_cam"])  # box axes in the world
        m = np.asarray(spec["target"]["matrix"])
        axes, extents = authored_axes(ROTATED[spec["target"]["model"]])
        j = _match(R_world, m[:3, :3] @ axes)  # placed by its resting rotation (+ variant scale) and a translation
        dims = np.asarray(ann["dimensions"])  # [W, H, L] along the box frame's z, y, x
        mesh_file = resolved(out, spec).target_mesh
        variant_extents = np.ptp(read_obj(mesh_file).vertices @ axes, axis=0)
        assert np.allclose(dims[[2, 1, 0]], variant_extents[j], atol=2e-4)
        # the file's tilt (about x / y) is undone by the resting pose: a box face lies on the floor
        assert np.abs(R_world[2]).max() > COS_HALF_DEGREE, R_world
        # our own projection of the 3D box vs the mask's extent
        K = np.asarray(image["K"])
        corners = np.asarray(ann["bbox3D_cam"])
        uv = corners @ K.T
        uv = uv[:, :2] / uv[:, 2:]
        projected = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
        ys, xs = np.nonzero(np.asarray(Image.open(folder / "mask.png")) == 1)
        extent = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
        assert np.abs(projected - extent).max() <= TIGHT_PX, (projected, extent)
        # contrast: the mesh file's axis-aligned box, placed the same way, is visibly too large
        v = read_obj(mesh_file).vertices
        lo, hi = v.min(0), v.max(0)
        aabb = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        cam = (aabb @ m[:3, :3].T + m[:3, 3]) @ R_w2c.T + t
        uv2 = cam @ K.T
        uv2 = uv2[:, :2] / uv2[:, 2:]
        naive = np.array([uv2[:, 0].min(), uv2[:, 1].min(), uv2[:, 0].max(), uv2[:, 1].max()])
        assert np.abs(naive - extent).max() > AXIS_ALIGNED_PX, (naive, extent)


def test_depth_is_a_ray_cast_of_the_rotated_gt_mesh(rotated_scenes):
    from parcel3d.core.release.validate import check_record

    out, scenes = rotated_scenes
    for _, rec, folder in scenes:
        ann = rec["annotations"][0]
        obj = read_obj(folder / "model" / "model.obj")
        # the GT mesh in its object frame is axis-aligned: its extents are the box's dimensions
        assert np.allclose(np.ptp(obj.vertices, axis=0), np.asarray(ann["dimensions"])[[2, 1, 0]], atol=1e-3)
        ids = np.asarray(Image.open(folder / "mask.png"))
        ys, xs = np.nonzero(ids == 1)
        pick = np.random.default_rng(1).choice(len(xs), size=min(400, len(xs)), replace=False)
        z = ray_cast_z(folder, ann, xs[pick], ys[pick])
        depth = exr.read_depth(folder / "depth.exr")[ys[pick], xs[pick]]
        ok = np.isfinite(z)
        assert ok.mean() > 0.95
        assert np.median(np.abs(depth[ok] - z[ok]) / z[ok]) < 0.002
        assert check_record(out, rec["image"], ann) == []
