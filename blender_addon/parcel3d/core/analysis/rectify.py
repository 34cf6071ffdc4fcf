"""Side views: each visible face of a parcel's 3D box rectified to a fixed-scale image (paper, Sec. 6).

The box frame is the annotation's object frame (x <-> L, y <-> H pointing down, z <-> W), so a face
is named by its outward normal: ``+x``, ``-x``, ``+y`` (bottom), ``-y`` (top), ``+z``, ``-z``. A
face's image is seen from outside the box; on the four side faces image *down* is +y (world down),
on the top and bottom faces image down is +z. Pixel (row i, column j) covers the square of side
1 / (pixels per metre) at that place of the face, so the same physical face has the same image size
in every observation: rectified faces of two photos can be compared pixel by pixel.

A pixel is valid when its centre projects inside the image, in front of the camera, and all four
pixels it is interpolated from belong to the parcel's visible mask (no occluder, no background).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerances as tol

FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
_AXIS = {"x": 0, "y": 1, "z": 2}
#: A pixel is valid when its bilinear mask weight reaches this (all four neighbours in the mask).
MASK_FULL = 1.0 - 1e-9


def extents_xyz(dimensions) -> np.ndarray:
    """Box edge lengths along the object frame's x, y, z from ``dimensions = [W, H, L]``."""
    w, h, l = (float(d) for d in dimensions)
    return np.array([l, h, w])


def face_frame(face: str, extents) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float]]:
    """Geometry of one face in the box frame.

    Returns
    -------
    centre : (3,) float, the face's centre
    right, down : (3,) float unit vectors of the image's columns and rows
    size : (width along right, height along down) in metres
    """
    e = np.asarray(extents, float)
    a = _AXIS[face[1]]
    n = np.zeros(3)
    n[a] = 1.0 if face[0] == "+" else -1.0
    down = np.array([0.0, 0.0, 1.0]) if a == 1 else np.array([0.0, 1.0, 0.0])
    right = np.cross(down, -n)  # camera convention: right = down x forward, forward = -n
    centre = n * e[a] / 2
    size = (float(np.abs(right) @ e), float(np.abs(down) @ e))
    return centre, right, down, size


def face_normal(face: str) -> np.ndarray:
    n = np.zeros(3)
    n[_AXIS[face[1]]] = 1.0 if face[0] == "+" else -1.0
    return n


def visible_faces(R_cam: np.ndarray, center_cam: np.ndarray, dimensions) -> list[tuple[str, float]]:
    """Faces turned towards the camera: ``(name, cos of the angle between normal and view ray)``,
    most frontal first, only those with cos > ``MIN_FACE_COS``."""
    R, c, e = np.asarray(R_cam, float), np.asarray(center_cam, float), extents_xyz(dimensions)
    out = []
    for face in FACES:
        centre, _, _, _ = face_frame(face, e)
        p = R @ centre + c
        n = R @ face_normal(face)
        cos = float(n @ (-p) / np.linalg.norm(p))
        if cos > tol.MIN_FACE_COS:
            out.append((face, cos))
    return sorted(out, key=lambda fc: -fc[1])


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sample (h, w, c) float at continuous pixel coordinates (pixel centres at +0.5)."""
    h, w = img.shape[:2]
    x, y = u - 0.5, v - 0.5
    x0 = np.clip(np.floor(x).astype(int), 0, w - 2)
    y0 = np.clip(np.floor(y).astype(int), 0, h - 2)
    fx, fy = np.clip(x - x0, 0, 1)[..., None], np.clip(y - y0, 0, 1)[..., None]
    return ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x0 + 1]
            + (1 - fx) * fy * img[y0 + 1, x0] + fx * fy * img[y0 + 1, x0 + 1])


@dataclass
class RectifiedFace:
    """image : (rows, cols, 3) float in [0, 1]; valid : (rows, cols) bool."""

    face: str
    image: np.ndarray
    valid: np.ndarray
    cos: float
    px_per_cm: float
    source_px_per_px: float  # image pixels per rectified pixel (< 1: the face was upsampled)


def rectify_face(rgb: np.ndarray, mask: np.ndarray, K: np.ndarray, R_cam: np.ndarray, center_cam: np.ndarray,
                 dimensions, face: str, px_per_cm: float = tol.PX_PER_CM) -> RectifiedFace:
    """Rectify one face.

    Parameters
    ----------
    rgb : (h, w, 3) uint8 or float in [0, 1]
    mask : (h, w) bool, the parcel's visible pixels
    K : (3, 3) float; R_cam (3, 3), center_cam (3,): object -> Omni3D camera
    """
    img = np.asarray(rgb)
    img = img.astype(float) / 255.0 if img.dtype == np.uint8 else img.astype(float)
    h, w = img.shape[:2]
    e = extents_xyz(dimensions)
    centre, right, down, (sw, sh) = face_frame(face, e)
    ppm = 100.0 * px_per_cm
    cols, rows = max(1, int(round(sw * ppm))), max(1, int(round(sh * ppm)))
    jj, ii = np.meshgrid((np.arange(cols) + 0.5) / cols - 0.5, (np.arange(rows) + 0.5) / rows - 0.5)
    pts = centre + (jj * sw)[..., None] * right + (ii * sh)[..., None] * down  # (rows, cols, 3) box frame
    cam = pts @ np.asarray(R_cam, float).T + np.asarray(center_cam, float)
    z = cam[..., 2]
    front = z > 0
    zs = np.where(front, z, 1.0)
    K = np.asarray(K, float)
    u = (K[0, 0] * cam[..., 0] + K[0, 1] * cam[..., 1]) / zs + K[0, 2]
    v = K[1, 1] * cam[..., 1] / zs + K[1, 2]
    inside = front & (u >= 0.5) & (u <= w - 0.5) & (v >= 0.5) & (v <= h - 0.5)
    m = _bilinear(np.asarray(mask, float)[..., None], u, v)[..., 0]
    valid = inside & (m >= MASK_FULL)
    out = np.where(valid[..., None], _bilinear(img, u, v), 0.0)
    cos = dict(visible_faces(R_cam, center_cam, dimensions)).get(face, 0.0)
    # image pixels per rectified pixel from the local Jacobian of the projection at the face centre
    du = np.hypot(np.diff(u, axis=1), np.diff(v, axis=1)).mean() if cols > 1 else 0.0
    dv = np.hypot(np.diff(u, axis=0), np.diff(v, axis=0)).mean() if rows > 1 else 0.0
    return RectifiedFace(face=face, image=out, valid=valid, cos=cos, px_per_cm=px_per_cm,
                         source_px_per_px=float(np.sqrt(max(du, 0) * max(dv, 0))))


def _box_blur(a: np.ndarray, r: int) -> np.ndarray:
    if r <= 0:
        return a
    pad = np.pad(a, [(r, r), (r, r)] + [(0, 0)] * (a.ndim - 2), mode="constant")
    c = pad.cumsum(0).cumsum(1)
    c = np.pad(c, [(1, 0), (1, 0)] + [(0, 0)] * (a.ndim - 2))
    k = 2 * r + 1
    return (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) / (k * k)


def _normalised(img: np.ndarray, common: np.ndarray) -> np.ndarray:
    """Blur within the common mask, then zero mean / unit std per channel over it (lighting)."""
    m = common.astype(float)[..., None]
    blurred = _box_blur(img * m, tol.CHANGE_BLUR_PX) / np.maximum(_box_blur(m, tol.CHANGE_BLUR_PX), 1e-12)
    vals = blurred[common]
    std = vals.std(axis=0)
    return (blurred - vals.mean(axis=0)) / np.where(std > 0, std, 1.0)


def compare_faces(a: np.ndarray, valid_a: np.ndarray, b: np.ndarray, valid_b: np.ndarray) -> dict:
    """Change between two rectified views of one face (same shape).

    Returns ``{"change": (rows, cols) float (0 outside the common pixels), "common": (rows, cols) bool,
    "score": mean change over common pixels, "changed_fraction", "common_fraction"}``; score NaN when
    fewer than ``MIN_FACE_VALID`` of the pixels are seen in both.
    """
    common = valid_a & valid_b
    frac = float(common.mean())
    change = np.zeros(common.shape)
    if frac < tol.MIN_FACE_VALID or common.sum() < 2:
        return {"change": change, "common": common, "score": float("nan"), "changed_fraction": float("nan"),
                "common_fraction": frac}
    diff = np.abs(_normalised(a, common) - _normalised(b, common)).mean(axis=2)
    change[common] = diff[common]
    return {"change": change, "common": common, "score": float(diff[common].mean()),
            "changed_fraction": float(np.mean(diff[common] > tol.CHANGE_THRESHOLD)), "common_fraction": frac}


#: Renaming of faces under a half turn of the box about its vertical (y) axis: the ambiguity of a
#: box frame (x -> -x, z -> -z). Top and bottom images turn by 180 degrees.
HALF_TURN = {"+x": "-x", "-x": "+x", "+z": "-z", "-z": "+z", "+y": "+y", "-y": "-y"}


def half_turn_image(face: str, img: np.ndarray) -> np.ndarray:
    """A face image as seen in the half-turned frame (identity for side faces)."""
    return img[::-1, ::-1] if face in ("+y", "-y") else img
