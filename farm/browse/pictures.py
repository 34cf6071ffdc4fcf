"""One scene's pictures (thumbnail and overlays), drawn in a worker process and keyed by its marker."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.atomic import write_bytes_atomic
from parcel3d.core.io.hashing import sha256_bytes

from . import overlays
from .files import BUILD_VERSION, DEPTH_PNG, HEAT_PNG, MASK_PNG, SCENE_DIR, THUMBS_DIR, THUMB_WIDTH

# --- one scene's pictures (in a worker process) ------------------------------------------------

def _scene_key(folder: Path | None) -> str | None:
    """The cache key of a scene's pictures: its _complete.json's sha256 and the build version."""
    if folder is None:
        return None
    try:
        data = (folder / layout.COMPLETE).read_bytes()
    except OSError:
        return None
    return f"v{BUILD_VERSION}-w{THUMB_WIDTH}-{sha256_bytes(data)}"


def _outputs(meta: dict) -> list[str]:
    """The browse-relative files a scene's meta says were made."""
    sid = meta["scene_id"]
    files = [f"{THUMBS_DIR}/{sid}.jpg"] if meta.get("thumb") else []
    for flag, name in (("mask", MASK_PNG), ("depth", DEPTH_PNG), ("heat", HEAT_PNG)):
        if meta.get(flag):
            files.append(f"{SCENE_DIR}/{sid}/{name}")
    return files


def scene_pictures(job: dict) -> dict:
    """Thumbnail and overlays of one scene (reused when its cache key matches); its meta and warnings."""
    from PIL import Image

    out, sid = Path(job["out"]), job["scene_id"]
    sources = {k: (Path(v) if v else None) for k, v in job["sources"].items()}
    warnings, missing = [], []
    for kind in ("rgb", "depth", "mask"):
        p = sources[kind]
        if p is None or not p.is_file():
            missing.append(kind)
            warnings.append(f"{p or job['scene_id']}: missing; "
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
            with Image.open(sources["rgb"]) as im:
                im.load()
                data, thumb_size = overlays.thumbnail(im, job["thumb_width"])
                size = im.size
            write_bytes_atomic(out / THUMBS_DIR / f"{sid}.jpg", data)
            meta["thumb"] = list(thumb_size)
        except OSError as exc:
            missing.append("rgb")
            warnings.append(f"{sources['rgb']}: cannot read ({' '.join(str(exc).split())}); "
                            f"scene {sid} is shown as missing")
    ids = depth = None
    if "mask" not in missing:
        try:
            with Image.open(sources["mask"]) as im:
                ids = np.asarray(im).astype(np.int64)
            if ids.shape != (size[1], size[0]):
                raise OSError(f"is {ids.shape[1]}x{ids.shape[0]}, the image {size[0]}x{size[1]}")
            write_bytes_atomic(scene_out / MASK_PNG, overlays.mask_overlay(ids, job["target_id"]))
            meta["mask"] = True
            meta["ids"] = [int(i) for i in np.unique(ids) if i != 0]
        except OSError as exc:
            ids = None
            missing.append("mask")
            warnings.append(f"{sources['mask']}: cannot read ({' '.join(str(exc).split())}); no mask overlay for {sid}")
    if "depth" not in missing:
        try:
            from parcel3d.core.io.exr import read_depth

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
        made = overlays.heat_overlay(depth, ids == job["target_id"], box, job["K"])
        if made:
            write_bytes_atomic(scene_out / HEAT_PNG, made[0])
            meta["heat"] = made[1]
    meta["missing"] = sorted(set(missing))
    return {"meta": meta, "key": None if missing else job["key"], "warnings": warnings, "reused": False}


