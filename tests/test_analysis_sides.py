"""Rectified side views: a box with a known texture, ray-traced independently, is rectified back to
that texture (PSNR); validity masks; the frame's half turn; change maps; the sides command."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from conftest import REPO
from parcel3d.core.analysis.rectify import (HALF_TURN, compare_faces, half_turn_image, rectify_face, visible_faces)
from parcel3d.core.geometry.cuboid_frame import corners_object

W, H = 480, 360
K = np.array([[520.0, 0, W / 2], [0, 520.0, H / 2], [0, 0, 1]])
DIMS = [0.20, 0.15, 0.30]  # W, H, L -> box x (L) 0.30, y (H) 0.15, z (W) 0.20
R = Rotation.from_euler("x", 25, degrees=True).as_matrix() @ Rotation.from_euler("y", 50, degrees=True).as_matrix()
C = np.array([0.02, 0.01, 0.75])


def texture(y, z):
    """A smooth colour pattern on the +x face, in box-frame metres (periods of 5-7 cm)."""
    return np.stack([0.5 + 0.3 * np.sin(2 * np.pi * y / 0.05) * np.cos(2 * np.pi * z / 0.07),
                     0.5 + 0.35 * np.cos(2 * np.pi * (y + z) / 0.06),
                     0.45 + 0.3 * np.sin(2 * np.pi * z / 0.05 + 1.0)], axis=-1)


def render(R_cam=R, center=C, ss=4):
    """Ray-trace the box (+x face textured, other faces grey): rgb (H, W, 3) float, mask (H, W) bool."""
    half = np.array([DIMS[2], DIMS[1], DIMS[0]]) / 2
    o = np.arange(ss) / ss + 0.5 / ss
    u, v = np.meshgrid(np.arange(W)[None, :] + o[:, None], np.arange(H)[None, :] + o[:, None])
    uu, vv = np.meshgrid((np.arange(W)[:, None] + o[None, :]).ravel(), (np.arange(H)[:, None] + o[None, :]).ravel())
    rays = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones_like(uu)], -1)
    origin = R_cam.T @ (-center)
    d = rays @ R_cam  # R^T ray
    best = np.full(uu.shape, np.inf)
    colour = np.zeros(uu.shape + (3,))
    for axis in range(3):
        for sign in (1.0, -1.0):
            t = (sign * half[axis] - origin[axis]) / d[..., axis]
            p = origin + t[..., None] * d
            others = [a for a in range(3) if a != axis]
            ok = (t > 0) & (t < best) & (np.abs(p[..., others]) <= half[others]).all(-1)
            best[ok] = t[ok]
            col = texture(p[..., 1], p[..., 2]) if (axis, sign) == (0, 1.0) else np.full(p.shape, 0.3 + 0.1 * axis)
            colour[ok] = col[ok]
    hit = np.isfinite(best)
    rgb = colour.reshape(H, ss, W, ss, 3).mean(axis=(1, 3))
    cover = hit.reshape(H, ss, W, ss).mean(axis=(1, 3))
    return rgb, cover == 1.0


@pytest.fixture(scope="module")
def photo():
    return render()


def face_centre_px(face_corners=(1, 2, 5, 6)):
    """Pixel of the +x face's centre (corners with x = +L/2), projected independently."""
    uv = (corners_object(DIMS) @ R.T + C) @ K.T
    return (uv[:, :2] / uv[:, 2:3])[list(face_corners)].mean(axis=0).astype(int)


def psnr(a, b):
    return 10 * np.log10(1.0 / np.mean((a - b) ** 2))


def test_the_rectified_face_reproduces_the_known_texture(photo):
    rgb, mask = photo
    assert dict(visible_faces(R, C, DIMS)).keys() >= {"+x"}
    r = rectify_face(rgb, mask, K, R, C, DIMS, "+x", px_per_cm=4)
    rows, cols = r.valid.shape
    assert (cols, rows) == (80, 60)  # W 20 cm x H 15 cm at 4 px/cm: fixed scale from the metric box
    assert r.valid.mean() > 0.9
    # documented orientation: on a side face image down = +y, and right = down x (-normal) = +z for +x
    y = ((np.arange(rows) + 0.5) / rows - 0.5) * DIMS[1]
    z = ((np.arange(cols) + 0.5) / cols - 0.5) * DIMS[0]
    expect = texture(*np.meshgrid(y, z, indexing="ij"))
    value = psnr(r.image[r.valid], expect[r.valid])
    print(f"PSNR of the rectified +x face against its texture: {value:.1f} dB")
    assert value > 30
    assert psnr(r.image[r.valid], expect[::-1][r.valid]) < value - 10  # a flipped image would not pass


def test_occluded_pixels_are_invalid_and_back_faces_are_not_visible(photo):
    rgb, mask = photo
    occluded = mask.copy()
    occluded[:, : face_centre_px()[0]] = False  # something in front of the face's left half
    full = rectify_face(rgb, mask, K, R, C, DIMS, "+x")
    part = rectify_face(rgb, occluded, K, R, C, DIMS, "+x")
    assert 0.05 < part.valid.mean() < full.valid.mean() - 0.1
    assert not (part.valid & ~full.valid).any()
    names = dict(visible_faces(R, C, DIMS))
    assert "-x" not in names and "+z" not in names  # turned away from the camera


def test_a_half_turned_frame_names_the_same_physical_face_oppositely(photo):
    rgb, mask = photo
    turned = R @ np.diag([-1.0, 1.0, -1.0])  # the same box, its frame turned 180 degrees about y
    for face in ("+x", "-y"):
        a = rectify_face(rgb, mask, K, R, C, DIMS, face)
        b = rectify_face(rgb, mask, K, turned, C, DIMS, HALF_TURN[face])
        assert np.allclose(a.image, half_turn_image(face, b.image), atol=1e-9)
        assert np.array_equal(a.valid, half_turn_image(face, b.valid))


def test_change_maps_find_a_patch_on_the_face(photo):
    rgb, mask = photo
    a = rectify_face(rgb, mask, K, R, C, DIMS, "+x")
    same = compare_faces(a.image, a.valid, a.image, a.valid)
    assert same["score"] == pytest.approx(0.0, abs=1e-12) and same["changed_fraction"] == 0.0
    tampered = rgb.copy()
    cx, cy = face_centre_px()
    tampered[cy - 12:cy + 12, cx - 12:cx + 12] = [0.95, 0.95, 0.9]  # a new label
    b = rectify_face(tampered, mask, K, R, C, DIMS, "+x")
    res = compare_faces(a.image, a.valid, b.image, b.valid)
    hot = res["change"] > 1.0
    rows, cols = np.nonzero(hot)
    assert 0.01 < res["changed_fraction"] < 0.3 and res["score"] > 0.05
    assert abs(rows.mean() - a.valid.shape[0] / 2) < 6 and abs(cols.mean() - a.valid.shape[1] / 2) < 6


def _scene(root, name, rgb, mask):
    folder = root / "scenes" / "test" / name
    (folder / "model").mkdir(parents=True)
    Image.fromarray(np.round(255 * rgb).astype(np.uint8)).save(folder / "rgb.png")
    Image.fromarray(mask.astype(np.uint8)).save(folder / "mask.png")
    corners = corners_object(DIMS) @ R.T + C
    uv = corners @ K.T
    uv = uv[:, :2] / uv[:, 2:3]
    ann = {"id": 1, "image_id": 1, "category_id": 0, "category_name": "normal box", "scene_id": name,
           "R_cam": R.tolist(), "center_cam": C.tolist(), "dimensions": DIMS, "bbox3D_cam": corners.tolist(),
           "keypoints": [x for p in uv for x in (*p, 2.0)], "model": f"scenes/test/{name}/model/model.obj"}
    rec = {"image": {"id": 1, "K": K.tolist(), "width": W, "height": H}, "annotations": [ann],
           "spec": {"target": {"instance_id": 1}}}
    (folder / "annotations.json").write_text(json.dumps(rec))
    return rec


def test_sides_and_compare_commands(tmp_path, photo):
    rgb, mask = photo
    rel = tmp_path / "rel"
    rec = _scene(rel, "test_000000", rgb, mask)
    (rel / "Parcel3D_test.json").write_text(json.dumps({"images": [rec["image"]], "annotations": rec["annotations"],
                                                        "categories": [{"id": 0, "name": "normal box"}]}))
    env = {**os.environ, "PARCEL3D_NO_PROGRESS": "1"}
    run = lambda *a: subprocess.run([sys.executable, "-m", "farm", *a], cwd=REPO, capture_output=True, text=True, env=env)  # noqa: E731
    proc = run("sides", "--release", str(rel))
    assert proc.returncode == 0, proc.stderr
    out = rel / "analysis" / "sides"
    faces = json.loads((out / "test" / "test_000000" / "sides.json").read_text())["faces"]
    assert faces[0]["face"] == "+x" and faces[0]["size_px"] == [80, 60]
    rgba = np.asarray(Image.open(out / "test" / "test_000000" / "face_+x.png"))
    assert rgba.shape == (60, 80, 4) and (rgba[..., 3] == 255).mean() > 0.9
    proc = run("sides", "--release", str(rel), "--compare", "test_000000", str(rel / "scenes/test/test_000000"))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "compare" / "test_000000__test_000000" / "compare.json").read_text())
    assert doc["score"] == pytest.approx(0.0, abs=1e-9) and doc["faces"]
    proc = run("sides", "--release", str(rel), "--compare", "test_000000", "no_such_scene")
    assert proc.returncode == 1 and proc.stderr.startswith("error: no_such_scene: not a scene folder")
    assert "Traceback" not in proc.stderr
