"""One scene's pictures (thumbnail and overlays), drawn in a worker process and keyed by its marker."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.atomic import write_bytes_atomic
from parcel3d.core.io.hashing import sha256_bytes
from parcel3d.core.io.safeio import check_regular, open_regular, read_bytes

from . import overlays
from .files import BUILD_VERSION, DEPTH_PNG, HEAT_PNG, MASK_PNG, SCENE_DIR, THUMBS_DIR, THUMB_WIDTH

# --- one scene's pictures (in a worker process) ------------------------------------------------

def _stat(path: Path | None) -> list[int] | None:
    """[size, mtime_ns] of a source file (links followed), None when it cannot be stat'ed."""
    if path is None:
        return None
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _scene_key(folder: Path | None, sources: dict[str, Path | None] | None = None, drawn: dict | None = None) -> str | None:
    """The cache key of a scene's pictures: the build version, its _complete.json's sha256, the size and
    mtime_ns of each source file (rgb, depth, mask: a file changed or truncated after the scene was
    finished is drawn again, and its problem reported) and what of the record the drawing uses
    (``drawn``: size, K, target id, box)."""
    if folder is None:
        return None
    try:
        data = read_bytes(folder / layout.COMPLETE, max_bytes=64 << 20, what="scene marker")
    except (Parcel3DError, OSError):
        return None
    stats = {k: _stat(Path(p) if p else None) for k, p in sorted((sources or {}).items())}
    extra = json.dumps({"sources": stats, "drawn": drawn}, sort_keys=True, allow_nan=False).encode()
    digest = sha256_bytes(data + b"\n" + extra)
    return f"v{BUILD_VERSION}-w{THUMB_WIDTH}-{digest}"


def _outputs(meta: dict) -> list[str]:
    """The browse-relative files a scene's meta says were made."""
    sid = meta["scene_id"]
    files = [f"{THUMBS_DIR}/{sid}.jpg"] if meta.get("thumb") else []
    for flag, name in (("mask", MASK_PNG), ("depth", DEPTH_PNG), ("heat", HEAT_PNG)):
        if meta.get(flag):
            files.append(f"{SCENE_DIR}/{sid}/{name}")
    return files


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _picture(path: Path, what: str):
    """A picture read from a checked regular file (a FIFO or a device is refused, never opened for
    blocking); OSError with the reason otherwise."""
    from PIL import Image

    try:
        with open_regular(path, what=what) as fh, Image.open(fh) as im:
            im.load()
            return im.copy()
    except Parcel3DError as exc:
        raise OSError(exc.problem) from None
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise OSError(_one_line(exc)) from None


def scene_pictures(job: dict) -> dict:
    """Thumbnail and overlays of one scene (reused when its cache key matches); its meta and warnings."""
    out, sid = Path(job["out"]), job["scene_id"]
    sources = {k: (Path(v) if v else None) for k, v in job["sources"].items()}
    warnings, missing = [], []
    for kind in ("rgb", "depth", "mask"):
        p = sources[kind]
        problem = "missing"
        if p is not None:
            try:
                check_regular(p, what={"rgb": "image", "depth": "depth map", "mask": "mask"}[kind])
                continue
            except Parcel3DError as exc:
                problem = "missing" if not os.path.lexists(p) else exc.problem
        missing.append(kind)
        warnings.append(f"{p or job['scene_id']}: {problem}; "
                        + (f"scene {sid} is shown as missing" if kind == "rgb" else f"no {kind} overlay for {sid}"))
    cached = job.get("cached")
    if (cached and job["key"] and cached.get("key") == job["key"] and not missing
            and all((out / f).is_file() for f in _outputs(cached["meta"]))):
        return {"meta": cached["meta"], "key": job["key"], "warnings": [], "reused": True}

    meta: dict = {"scene_id": sid, "thumb": None, "mask": False, "depth": None, "heat": None}
    scene_out = out / SCENE_DIR / sid
    size = (job["width"], job["height"])
    if "rgb" not in missing:
        try:
            im = _picture(sources["rgb"], "image")
            if im.size != size:
                raise OSError(f"is {im.size[0]}x{im.size[1]}, its image record says {size[0]}x{size[1]}")
            data, thumb_size = overlays.thumbnail(im, job["thumb_width"])
            write_bytes_atomic(out / THUMBS_DIR / f"{sid}.jpg", data)
            meta["thumb"] = list(thumb_size)
        except OSError as exc:
            missing.append("rgb")
            warnings.append(f"{sources['rgb']}: cannot read ({_one_line(exc)}); scene {sid} is shown as missing")
    ids = depth = None
    if "mask" not in missing:
        try:
            ids = np.asarray(_picture(sources["mask"], "mask")).astype(np.int64)
            if ids.shape != (size[1], size[0]):
                raise OSError(f"is {ids.shape[1] if ids.ndim > 1 else '?'}x{ids.shape[0]}, the image {size[0]}x{size[1]}")
            write_bytes_atomic(scene_out / MASK_PNG, overlays.mask_overlay(ids, job["target_id"]))
            meta["mask"] = True
            meta["ids"] = [int(i) for i in np.unique(ids) if i != 0]
        except OSError as exc:
            ids = None
            missing.append("mask")
            warnings.append(f"{sources['mask']}: cannot read ({_one_line(exc)}); no mask overlay for {sid}")
    if "depth" not in missing:
        try:
            from parcel3d.core.io.exr import read_depth

            check_regular(sources["depth"], what="depth map")  # OpenEXR opens by name: a FIFO would block it
            depth = read_depth(sources["depth"])
            if depth.shape != (size[1], size[0]):
                raise Parcel3DError(sources["depth"], f"is {depth.shape[1]}x{depth.shape[0]}, "
                                                      f"the image {size[0]}x{size[1]}")
            made = overlays.depth_overlay(depth)
            if made:
                write_bytes_atomic(scene_out / DEPTH_PNG, made[0])
                meta["depth"] = made[1]
        except Parcel3DError as exc:
            depth = None
            missing.append("depth")
            warnings.append(f"{exc}; no depth overlay for {sid}")
    box = job.get("box")
    if job.get("damaged") and box is not None and ids is not None and depth is not None:
        try:
            with np.errstate(all="ignore"):
                made = overlays.heat_overlay(depth, ids == job["target_id"], box, job["K"])
        except (ValueError, FloatingPointError) as exc:
            made = None
            warnings.append(f"{sources['depth']}: no damage heat map for {sid} ({_one_line(exc)})")
        if made:
            write_bytes_atomic(scene_out / HEAT_PNG, made[0])
            meta["heat"] = made[1]
    meta["missing"] = sorted(set(missing))
    return {"meta": meta, "key": None if missing else job["key"], "warnings": warnings, "reused": False}
