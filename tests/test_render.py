"""Rendered scenes checked independently: our own projection and ray casts against Blender's output."""

import copy
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, add_env_asset, copy_release, rehash as _rehash
from raycast_oracle import ray_cast_z
from PIL import Image, ImageDraw

from parcel3d.core.io import exr
from parcel3d.core.release import rle
from parcel3d.core.io.objio import read_obj

pytestmark = pytest.mark.blender
bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


def _scene(out, spec):
    folder = out / "scenes" / spec["split"] / spec["scene_id"]
    return folder, json.loads((folder / "annotations.json").read_text())


def test_outputs_exist_and_have_the_right_formats(release):
    out, chosen = release
    for spec in chosen:
        folder, rec = _scene(out, spec)
        rgb = Image.open(folder / "rgb.png")
        assert rgb.mode == "RGB" and rgb.size == (160, 120)
        ids = np.asarray(Image.open(folder / "mask.png"))
        assert ids.dtype == np.uint8 and set(np.unique(ids)) <= {0, 1, *[d["instance_id"] for d in spec["distractors"]]}
        depth = exr.read_depth(folder / "depth.exr")
        assert depth.dtype == np.float32 and depth.shape == (120, 160)
        assert np.isinf(depth[ids == 0]).mean() > 0.95 and np.isfinite(depth[ids == 1]).all()
        assert (folder / "model/model.obj").is_file() and (folder / "model/model.binvox").read_bytes().startswith(b"#binvox 1")
        assert rec["spec"] == spec and (folder / "_complete.json").is_file()


def _project_silhouette(ann, vertices, faces, w, h):
    """Our own projection: Pix3D camera -> Omni3D camera -> pixels, triangles drawn with PIL."""
    R, t = np.asarray(ann["model_R"]), np.asarray(ann["model_t"])
    cam = (vertices @ R.T + t) * np.array([-1.0, -1.0, 1.0])
    f, px, py = ann["K"]
    uv = np.stack([f * cam[:, 0] / cam[:, 2] + px, f * cam[:, 1] / cam[:, 2] + py], 1) - 0.5  # PIL: centres on ints
    img = Image.new("L", (w, h))
    draw = ImageDraw.Draw(img)
    for tri in faces:
        draw.polygon([tuple(uv[i]) for i in tri], fill=1)
    return np.asarray(img).astype(bool)


def test_gt_mesh_projects_onto_the_mask(release):
    out, chosen = release
    spec = chosen[2]  # no distractors: the mask is the whole silhouette
    folder, rec = _scene(out, spec)
    ann = rec["annotations"][0]
    obj = read_obj(folder / "model/model.obj")
    ours = _project_silhouette(ann, obj.vertices, obj.faces, 160, 120)
    mask = np.asarray(Image.open(folder / "mask.png")) == 1
    iou = (ours & mask).sum() / (ours | mask).sum()
    assert iou >= 0.9, iou
    assert ann["visibility"] == pytest.approx(1.0, abs=0.02)


def test_depth_matches_ray_cast_of_the_gt_mesh(release):
    out, chosen = release
    for spec in chosen:
        folder, rec = _scene(out, spec)
        ann = rec["annotations"][0]
        mask = rle.decode(ann["segmentation"])
        ys, xs = np.nonzero(mask)
        pick = np.random.default_rng(0).choice(len(xs), size=min(300, len(xs)), replace=False)
        z = ray_cast_z(folder, ann, xs[pick], ys[pick])
        depth = exr.read_depth(folder / "depth.exr")[ys[pick], xs[pick]]
        ok = np.isfinite(z)
        assert ok.mean() > 0.9
        rel = np.abs(depth[ok] - z[ok]) / z[ok]
        assert np.median(rel) <= 0.01, np.median(rel)


def test_visibility_is_measured_from_masks(release):
    out, chosen = release
    for spec in chosen:
        _, rec = _scene(out, spec)
        ann = rec["annotations"][0]
        assert ann["visibility"] == pytest.approx(ann["area"] / ann["visible_pixels_unoccluded"], abs=1e-6)
        assert ann["visibility"] >= 0.7 or ann["occlusion_resamples"]


def test_merged_release_validates_and_tampering_is_caught(release, tmp_path):
    from parcel3d.core.release.validate import validate_dataset, validate_release

    out, _ = release
    checked, problems = validate_release(out)
    assert checked == 3 and problems == []
    split = next(out.glob("Parcel3D_*.json"))
    data = json.loads(split.read_text())
    broken = copy.deepcopy(data)
    broken["annotations"][0]["model_R"][0][0] *= -1
    broken["annotations"][0]["bbox2D_proj"][0] += 3
    found = validate_dataset(out, broken)
    assert any("model_R" in p for p in found) and any("bbox2D_proj" in p for p in found)


def test_same_spec_renders_identically_in_a_moved_copy_of_the_release(release, tmp_path):
    from parcel3d.bl.render import render_spec

    out, chosen = release
    moved = copy_release(out, tmp_path / "elsewhere" / "rel")
    render_spec(chosen[0], moved)
    a, _ = _scene(out, chosen[0])
    b, _ = _scene(moved, chosen[0])
    for name in ("rgb.png", "mask.png", "annotations.json", "model/model.obj"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert np.array_equal(exr.read_depth(a / "depth.exr"), exr.read_depth(b / "depth.exr"))


def test_worker_script_skips_done_scenes_and_isolates_a_corrupt_line(release, specs, tmp_path):
    out, chosen = release
    lines = (out / "specs/scenes.jsonl").read_text().splitlines()
    bad = tmp_path / "scenes.jsonl"
    bad.write_text("\n".join(lines[:2] + ['{"version": 1, "index": 99, "broken": tru'] + [json.dumps(specs[3])]) + "\n")
    # the script a real Blender runs (blender -b --python farm/render/blender_worker.py -- ...), here under the bpy wheel
    proc = subprocess.run([sys.executable, str(REPO / "farm/render/blender_worker.py"), "--", "--specs", str(bad),
                           "--out", str(out)], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 1
    assert "1 rendered, 2 already done, 1 failed" in proc.stdout
    assert f"{bad}:3: not valid JSON" in proc.stdout
    assert (out / "scenes" / specs[3]["split"] / specs[3]["scene_id"] / "_complete.json").is_file()
    assert not list((out / "scenes").glob("*/.*partial*"))


def test_grounded_effects_render(specs, planned, tmp_path):
    from parcel3d.bl.render import render_spec
    from parcel3d.core.release.validate import check_record

    spec = copy.deepcopy(specs[4])
    spec["effects"] = {"floor": True, "dof": {"fstop": 4.0, "focus_m": spec["camera"]["distance_m"]},
                       "motion": [0.003, 0.0, 0.0], "exposure": 0.3, "noise_sigma": 0.01}
    spec = _rehash(spec)
    tmp_path = copy_release(planned, tmp_path / "rel")
    rec, _ = render_spec(spec, tmp_path)
    folder = tmp_path / "scenes" / spec["split"] / spec["scene_id"]
    depth = exr.read_depth(folder / "depth.exr")
    assert np.isfinite(depth).mean() > 0.3  # the floor has depth too
    assert check_record(tmp_path, rec["image"], rec["annotations"][0]) == []


def test_env_map_loads_and_an_undecodable_map_names_itself(specs, planned, shared_dir, tmp_path):
    from parcel3d.bl.render import render_spec
    from parcel3d.core.errors import Parcel3DError

    rel = copy_release(planned, tmp_path / "rel")
    spec = copy.deepcopy(specs[5])
    env_id, digest = add_env_asset(rel, shared_dir / "hdri/venice_sunset_1k.hdr", "venice")
    spec["environment"] = {"kind": "map", "asset": env_id, "strength": 1.0, "rotation_deg": 90.0}
    spec["assets"][env_id] = digest
    rec, _ = render_spec(_rehash(spec), rel)
    rgb = np.asarray(Image.open(rel / rec["image"]["file_path"]))
    assert rgb.std() > 5  # a real environment, not a flat colour
    broken = tmp_path / "broken.hdr"
    broken.write_bytes((shared_dir / "hdri/venice_sunset_1k.hdr").read_bytes()[:200])
    env_id, digest = add_env_asset(rel, broken, "broken")
    spec["environment"]["asset"] = env_id
    spec["assets"] = {k: v for k, v in spec["assets"].items() if not k.startswith("env:")} | {env_id: digest}
    spec = _rehash(spec)
    with pytest.raises(Parcel3DError) as err:
        render_spec(spec, rel)
    assert "assets/envmaps/broken.hdr" in str(err.value) and "environment map" in str(err.value)
    marker = json.loads((rel / "scenes" / spec["split"] / spec["scene_id"] / "_complete.json").read_text())
    assert marker["spec_hash"] == rec["spec"]["hash"] != spec["hash"]  # the good render is left untouched
    assert not list((rel / "scenes" / spec["split"]).glob(".*"))  # no partial folder left


def test_authored_envmap_renders_an_hdr_panorama(tmp_path):
    from parcel3d.bl.envmaps import render_envmap
    from parcel3d.core.envmaps.rooms import ROOMS

    assert len(ROOMS) >= 6
    path = render_envmap("office", tmp_path / "office.exr", size=(64, 32), samples=2)
    rgba = exr.read_channels(path)["RGBA"]
    assert rgba.shape == (32, 64, 4) and rgba.dtype == np.float32 and np.isfinite(rgba).all()
    assert rgba[..., :3].max() > 1.0  # lamps and the window are brighter than white: a real HDR
    assert not list(tmp_path.glob(".*"))  # written atomically
