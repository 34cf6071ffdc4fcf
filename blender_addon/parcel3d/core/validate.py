"""Checks every annotation record of a release against its files and against geometry.

Each check recomputes its quantity independently of how the record was produced (corners
from centre/rotation/dimensions, projections from K, depth from the GT mesh).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from . import exr, raster, rle
from .camera import OMNI_TO_PIX3D, project
from .cuboid_frame import corners_object
from .objio import read_obj

#: Tolerances of the checks.
PROJ_TOL_PX = 0.5
ROTATION_TOL = 1e-6
CORNER_TOL_M = 1e-6
DEPTH_REL_TOL = 0.01        # median relative depth error over the mask
INTACT_FILL_TOL = 0.03      # intact GT mesh extents vs box dimensions (relative)
DAMAGED_INSIDE_TOL = 0.30   # crushed board bulges past its original box (measured up to ~1.2x)


def check_record(release: Path, image: dict, ann: dict) -> list[str]:
    """Problems found with one annotation (empty list when it is sound)."""
    problems = []
    K = np.asarray(image["K"], float)
    R = np.asarray(ann["R_cam"], float)
    c = np.asarray(ann["center_cam"], float)
    corners = np.asarray(ann["bbox3D_cam"], float)
    if abs(np.linalg.det(R) - 1) > ROTATION_TOL or np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOL:
        problems.append(f"R_cam is not a proper rotation (det {np.linalg.det(R):.6f})")
    expect = c + corners_object(ann["dimensions"]) @ R.T
    if np.abs(expect - corners).max() > CORNER_TOL_M:
        problems.append("bbox3D_cam does not match center_cam, R_cam and dimensions in Omni3D corner order")
    if np.abs(OMNI_TO_PIX3D @ np.asarray(ann["model_R"]) - R).max() > ROTATION_TOL or \
            np.abs(OMNI_TO_PIX3D @ np.asarray(ann["model_t"]) - c).max() > CORNER_TOL_M:
        problems.append("model_R / model_t disagree with R_cam / center_cam")
    if not ann["behind_camera"]:
        uv = project(K, corners)
        x0, y0, x1, y1 = ann["bbox2D_proj"]
        if (uv[:, 0] < x0 - PROJ_TOL_PX).any() or (uv[:, 0] > x1 + PROJ_TOL_PX).any() or \
                (uv[:, 1] < y0 - PROJ_TOL_PX).any() or (uv[:, 1] > y1 + PROJ_TOL_PX).any():
            problems.append("projected corners fall outside bbox2D_proj")
        if abs(uv[:, 0].min() - x0) > PROJ_TOL_PX or abs(uv[:, 1].max() - y1) > PROJ_TOL_PX:
            problems.append("bbox2D_proj is not the projected box")
        kp = np.asarray(ann["keypoints"], float).reshape(8, 3)[:, :2]
        if np.abs(kp - uv).max() > PROJ_TOL_PX:
            problems.append("keypoints are not the projected corners")
    mask = rle.decode(ann["segmentation"])
    if int(mask.sum()) != ann["area"]:
        problems.append("area differs from the segmentation's pixel count")
    ids = np.asarray(Image.open(release / Path(image["file_path"]).parent / "mask.png"))
    if not np.array_equal(ids == 1, mask):
        problems.append("segmentation differs from mask.png's target pixels")
    if mask.any():
        ys, xs = np.nonzero(mask)
        extent = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
        if [float(v) for v in extent] != [float(v) for v in ann["bbox2D_tight"]]:
            problems.append(f"bbox2D_tight {ann['bbox2D_tight']} is not the mask's extent {extent}")
    problems += _check_mesh_and_depth(release, image, ann, mask, K, R, c)
    return problems


def _check_mesh_and_depth(release, image, ann, mask, K, R, c) -> list[str]:
    problems = []
    model_path = release / ann["model"]
    if not model_path.is_file():
        return [f"{model_path}: GT mesh missing"]
    v = read_obj(model_path).vertices
    faces = read_obj(model_path).faces
    half = np.asarray([ann["dimensions"][2], ann["dimensions"][1], ann["dimensions"][0]]) / 2
    lo, hi = v.min(0), v.max(0)
    if ann["category_name"] == "normal box":
        if np.abs((hi - lo) / (2 * half) - 1).max() > INTACT_FILL_TOL:
            problems.append(f"intact GT mesh extents {np.round(hi - lo, 4).tolist()} do not fill the box")
    if (np.abs(v) > half * (1 + DAMAGED_INSIDE_TOL) + 1e-4).any():
        problems.append("GT mesh pokes out of its box")
    depth_path = release / Path(image["file_path"]).parent / "depth.exr"
    depth = exr.read_depth(depth_path)
    tris = raster.mesh_triangles_cam(v, faces, R, c)
    ref, _ = raster.rasterize(tris, np.ones(len(tris), int), K, image["width"], image["height"])
    both = mask & np.isfinite(ref) & np.isfinite(depth)
    if both.sum() < 0.5 * max(1, mask.sum()):
        problems.append("depth.exr has no depth over most of the target mask")
    elif np.median(np.abs(depth[both] - ref[both]) / ref[both]) > DEPTH_REL_TOL:
        problems.append("depth.exr disagrees with the GT mesh over the mask")
    return problems


def validate_dataset(release: Path, dataset: dict) -> list[str]:
    """Problems across one merged Omni3D file: ``file_path: problem`` lines."""
    release = Path(release)
    images = {im["id"]: im for im in dataset["images"]}
    out = []
    for ann in dataset["annotations"]:
        image = images.get(ann["image_id"])
        if image is None:
            out.append(f"annotation {ann['id']}: no image {ann['image_id']}")
            continue
        rgb = release / image["file_path"]
        if not rgb.is_file():
            out.append(f"{rgb}: image missing")
            continue
        try:
            problems = check_record(release, image, ann)
        except Exception as exc:  # a broken file is a finding, not a crash
            problems = [f"{type(exc).__name__}: {' '.join(str(exc).split())}"]
        out += [f"{image['file_path']}: {p}" for p in problems]
    return out


def validate_release(release: Path, datasets: Path | None = None) -> tuple[int, list[str]]:
    """(records checked, problems) over every ``Parcel3D_<split>.json`` of a release (found in
    ``datasets``, by default the release folder itself)."""
    release = Path(release)
    files = sorted(Path(datasets or release).glob("Parcel3D_*.json"))
    if not files:
        return 0, [f"{release}: no Parcel3D_<split>.json (run merge first)"]
    checked, problems = 0, []
    for f in files:
        data = json.loads(f.read_text(encoding="utf-8"))
        checked += len(data["annotations"])
        problems += validate_dataset(release, data)
    return checked, problems
