"""Everything a rendered scene writes besides the render itself (pure numpy, no Blender).

Given the spec and the render's passes (instance ids of the full scene and of the target
alone, z-depth), build the mask, the depth file, the GT mesh in the object frame, its voxels
and the Omni3D records.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np
import trimesh
from PIL import Image
from scipy import ndimage

from ..errors import Parcel3DError
from ..io import binvox, exr
from ..geometry import raster
from ..geometry.camera import intrinsics, world_to_omni
from ..io.atomic import link_or_copy, write_bytes_atomic, write_json_atomic, write_text_atomic
from ..io.hashing import sha256_file
from ..layout import ANNOTATIONS, COMPLETE, DAMAGE_MASK, DEPTH, MASK, scene_dir_rel
from ..io.objio import read_obj, write_obj
from ..release.omni3d import annotation_record, image_record
from . import damage_mask


def camera_of(spec: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K (3, 3), R_world_to_omni (3, 3), t (3,)) of a spec's camera."""
    r, c = spec["render"], spec["camera"]
    K = intrinsics(c["focal_mm"], r["width"], r["height"], c["sensor_mm"])
    R, t = world_to_omni(np.asarray(c["matrix"], float))
    return K, R, t


def object_pose(spec: dict) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """(R_cam (3, 3), center_cam (3,), dimensions) of the target box in the Omni3D camera frame."""
    _, R, t = camera_of(spec)
    box = spec["target"]["box"]
    R_cam = R @ np.asarray(box["R_world"], float)
    center_cam = R @ np.asarray(box["center_world"], float) + t
    return R_cam, center_cam, [float(d) for d in box["dimensions"]]


def gt_mesh_object_frame(spec: dict, mesh_path):
    """The target mesh in its object (box) frame, with UVs: (ObjMesh, (n, 3) vertices)."""
    obj = read_obj(mesh_path)
    m = np.asarray(spec["target"]["matrix"], float)
    world = obj.vertices @ m[:3, :3].T + m[:3, 3]
    box = spec["target"]["box"]
    R = np.asarray(box["R_world"], float)
    local = (world - np.asarray(box["center_world"], float)) @ R  # R^T (p - c)
    return obj, local


def mask_png(instance: np.ndarray) -> bytes:
    """Instance ids as PNG: 8-bit when ids fit, else 16-bit."""
    ids = np.asarray(instance)
    img = Image.fromarray(ids.astype(np.uint8), mode="L") if ids.max(initial=0) < 256 else \
        Image.fromarray(ids.astype(np.uint16))
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def clipped_fraction(rgb: np.ndarray) -> float:
    """The share of pixels with a saturated channel ((h, w, 3) uint8): blown-out highlights."""
    return float((np.asarray(rgb).max(axis=-1) >= 255).mean())


def finalize_rgb(source: Path, rgb_path: Path, noise_sigma: float, seed: int) -> float:
    """Encode the render's 8-bit pixels (``source``, any image PIL reads: the renderer's uncompressed
    output) as ``rgb_path``'s PNG without metadata, adding seeded Gaussian sensor noise
    (``noise_sigma`` in [0, 1] units) when asked; returns the image's :func:`clipped_fraction`."""
    try:
        with Image.open(source) as im:
            img = np.asarray(im.convert("RGB"))
    except OSError as exc:  # the renderer's file cut short (a full disk) or missing
        raise Parcel3DError(source, f"cannot read the render's pixels: {exc}") from None
    if noise_sigma > 0:
        noise = np.random.default_rng(seed).normal(0.0, noise_sigma, img.shape)
        img = np.clip(np.round((img / 255.0 + noise) * 255.0), 0, 255)
    buf = io.BytesIO()
    Image.fromarray(img.astype(np.uint8)).save(buf, format="PNG", compress_level=6)
    write_bytes_atomic(rgb_path, buf.getvalue())
    return clipped_fraction(img)


def binvox_bytes(vertices: np.ndarray, faces: np.ndarray, dims, res: int) -> bytes:
    """Occupancy of the GT mesh on a res^3 grid centred on its box, spanning the box's largest edge
    (binvox), or the mesh where it reaches further (a damaged parcel bulging a little out of its box).

    Parameters
    ----------
    vertices : (n, 3) float, the GT mesh in the object frame (metres)
    faces : (m, 3) int
    dims : [W, H, L] of its box
    res : cells per side (the spec's ``render.voxel_res``)

    A voxel is occupied when the surface passes through it (dense surface samples) or it is
    enclosed: solid for closed meshes, a shell for open ones. The header follows the binvox
    convention (see :mod:`.binvox`): ``translate`` is the grid's minimum corner, ``scale`` its edge.
    """
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    side = max(float(max(dims)), 2.0 * float(np.abs(vertices).max())) * 1.0001
    pitch = side / res
    count = int(min(200_000, max(5_000, 4 * mesh.area / (pitch / 2) ** 2)))
    samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
    idx = np.clip(((samples + side / 2) / pitch).astype(int), 0, res - 1)
    grid = np.zeros((res, res, res), dtype=bool)
    grid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    grid = ndimage.binary_fill_holes(grid)
    return binvox.encode(grid, translate=(-side / 2,) * 3, scale=side)


def write_gt_model(spec: dict, files, folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """``model/model.obj`` (+ mtl, texture) in the object frame and ``model/model.binvox``."""
    obj, local = gt_mesh_object_frame(spec, files.target_mesh)
    model_dir = folder / "model"
    model_dir.mkdir(parents=True, exist_ok=True)
    texture = files.target_texture
    tex_name = None
    if texture:
        tex_name = "texture" + Path(texture).suffix.lower()
        link_or_copy(texture, model_dir / tex_name)
    mtl = "newmtl material_0\nKd 1.000000 1.000000 1.000000\n" + (f"map_Kd {tex_name}\n" if tex_name else "")
    write_text_atomic(model_dir / "model.mtl", mtl)
    write_obj(model_dir / "model.obj", local, obj.faces, uvs=obj.uvs if obj.face_uvs is not None else None,
              face_uvs=obj.face_uvs, mtllib="model.mtl", material="material_0",
              header="Parcel3D GT mesh in the object (box) frame: x = L, y = H (down), z = W; metres")
    write_bytes_atomic(model_dir / "model.binvox",
                       binvox_bytes(local, obj.faces, spec["target"]["box"]["dimensions"],
                                    spec["render"]["voxel_res"]))
    return local, obj.faces


def gt_depth(spec: dict, vertices_obj: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Z-depth of the GT mesh alone, rasterised at pixel centres: (h, w) float32, +inf background."""
    K, _, _ = camera_of(spec)
    R_cam, center_cam, _ = object_pose(spec)
    tris = raster.mesh_triangles_cam(vertices_obj, faces, R_cam, center_cam)
    depth, _ = raster.rasterize(tris, np.ones(len(tris), int), K, spec["render"]["width"], spec["render"]["height"])
    return depth


def finish_scene(spec: dict, files, folder: Path, full_ids: np.ndarray, target_ids: np.ndarray, depth: np.ndarray,
                 resamples: list[dict], device: dict | None = None,
                 clipped: float | Callable[[], float] | None = None) -> dict:
    """Write mask.png, depth.exr, model/, damage_mask.png (when asked) and annotations.json into
    ``folder``; return the record.

    Parameters
    ----------
    full_ids : (h, w) int, instance ids of the whole scene (0 background, 1 target, 2.. distractors)
    target_ids : (h, w) int, instance ids with the target alone in the scene
    depth : (h, w) float, z-depth of the whole scene, Cycles' background value or +inf for no hit
    device : the render device's record (core.config.devices.record), kept as ``render_device``
    clipped : the RGB image's :func:`clipped_fraction`, or a function returning it (called last, so
        the PNG can be encoded meanwhile)
    """
    folder = Path(folder)
    depth = np.where(depth >= exr.BACKGROUND_DEPTH, np.inf, depth).astype(np.float32)
    write_bytes_atomic(folder / MASK, mask_png(full_ids))
    exr.write_depth(folder / DEPTH, depth)
    local, faces = write_gt_model(spec, files, folder)
    visible = full_ids == spec["target"]["instance_id"]
    unoccluded = int((target_ids == spec["target"]["instance_id"]).sum())
    ref = gt_depth(spec, local, faces)
    both = visible & np.isfinite(depth) & np.isfinite(ref)
    depth_error = float(np.mean(np.abs(depth[both] - ref[both]))) if both.any() else -1.0  # -1: not measurable
    K, _, _ = camera_of(spec)
    R_cam, center_cam, dims = object_pose(spec)
    rel = scene_dir_rel(spec)  # paths in records are relative to the release
    damaged_pixels, damage_mask_path = None, None
    if spec["render"]["damage_mask"]:
        dmask = damage_mask.damage_mask(visible, ref, K, R_cam, center_cam, spec)
        write_bytes_atomic(folder / DAMAGE_MASK, mask_png(dmask))
        damaged_pixels, damage_mask_path = int((dmask > 0).sum()), f"{rel}/{DAMAGE_MASK}"
    r = spec["render"]
    clipped = clipped() if callable(clipped) else clipped
    record = {
        "image": image_record(spec["index"] + 1, f"{rel}/rgb.png", r["width"], r["height"], K),
        "annotations": [annotation_record(
            ann_id=spec["index"] + 1, image_id=spec["index"] + 1, category=spec["category"], K=K,
            width=r["width"], height=r["height"], R_cam=R_cam, center_cam=center_cam, dimensions=dims,
            visible_mask=visible, unoccluded_pixels=unoccluded, depth_error=depth_error,
            lidar_pts=int((visible & np.isfinite(depth)).sum()),
            model_path=f"{rel}/model/model.obj", voxel_path=f"{rel}/model/model.binvox",
            extra={"scene_id": spec["scene_id"], "spec_hash": spec["hash"], "seed": spec["seed"],
                   "target_asset": spec["target"]["asset"],
                   "source_model": spec["target"]["model"], "variant": spec["target"]["variant"],
                   "distractors": [d["model"] for d in spec["distractors"]], "damage": spec["target"]["damage"],
                   "damage_types": list((spec["target"]["damage"] or {}).get("types", [])),
                   "damage_mask_path": damage_mask_path, "damaged_pixels": damaged_pixels,
                   "texture": spec["texture"], "decals": spec["decals"], "occlusion_resamples": resamples,
                   "depth_unit": "metres", "visible_pixels_unoccluded": unoccluded,
                   "render_device": device or {"kind": "cpu"},
                   "clipped_fraction": None if clipped is None else round(clipped, 6)})],
        "spec": spec,
    }
    write_json_atomic(folder / ANNOTATIONS, record)
    return record


def write_complete_marker(folder: Path, spec: dict, blender_version: str = "", device: dict | None = None) -> None:
    """Checksums of every output, the spec hash, the engine and the device, written last: the scene
    is finished. No timings here (they go to ``OUT/logs/timings``): two renders of one spec give the
    same bytes.
    """
    sums = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != COMPLETE:
            sums[p.relative_to(folder).as_posix()] = sha256_file(p)
    marker = {"sha256": sums, "spec_hash": spec["hash"], "blender": blender_version,
              "device": device or {"kind": "cpu"}}
    write_json_atomic(folder / COMPLETE, marker)
