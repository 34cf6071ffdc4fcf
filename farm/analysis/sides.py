"""``python -m farm sides``: rectified side views of every annotated parcel, and ``--compare A B``."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from parcel3d.core import layout
from parcel3d.core.layout import ANNOTATIONS
from parcel3d.core import tolerances as tol
from parcel3d.core.analysis.rectify import (HALF_TURN, RectifiedFace, compare_faces, half_turn_image, rectify_face, visible_faces)
from parcel3d.core.release.preview import draw_box

from ..progress import bar
from .pictures import change_tile, face_tile, labelled_row, save_png, stack
from .release_io import AnalysisError, read_image, read_json


@dataclass
class Observation:
    """One photo of one parcel: rgb (h, w, 3) uint8, mask (h, w) bool, K (3, 3), pose and box."""

    name: str
    folder: Path
    rgb: np.ndarray
    mask: np.ndarray
    K: np.ndarray
    R_cam: np.ndarray
    center_cam: np.ndarray
    dimensions: list
    ann: dict


def scene_folder(release: Path | None, ref: str) -> Path:
    """A scene folder from a path (folder or its annotations.json) or a scene id inside ``release``."""
    p = Path(ref)
    if p.name == ANNOTATIONS:
        p = p.parent
    if (p / ANNOTATIONS).is_file():
        return p
    if release is not None and "/" not in ref:
        found = sorted(Path(release).glob(f"scenes/*/{ref}/annotations.json"))
        if found:
            return found[0].parent
    raise AnalysisError(ref, "not a scene folder, annotations.json or scene id of the release"
                             + ("" if release else " (give --release to look scene ids up)"))


def load_observation(folder: Path, index: int = 0) -> Observation:
    record = read_json(folder / ANNOTATIONS, "scene annotations")
    try:
        ann = record["annotations"][index]
        image = record["image"]
        K = np.asarray(image["K"], float).reshape(3, 3)
        R, c = np.asarray(ann["R_cam"], float).reshape(3, 3), np.asarray(ann["center_cam"], float).reshape(3)
        dims = [float(d) for d in ann["dimensions"]]
    except (KeyError, IndexError, TypeError, ValueError):
        raise AnalysisError(folder / ANNOTATIONS, "needs image.K and an annotation with R_cam, center_cam, "
                                                         "dimensions") from None
    target = int(record.get("spec", {}).get("target", {}).get("instance_id", 1))
    rgb = np.asarray(read_image(folder / layout.RGB, "scene image").convert("RGB"))
    mask = np.asarray(read_image(folder / layout.MASK, "scene mask")) == target
    if rgb.shape[:2] != mask.shape:
        raise AnalysisError(folder / layout.MASK, f"size {mask.shape[::-1]} differs from rgb.png {rgb.shape[1::-1]}")
    return Observation(name=ann.get("scene_id", folder.name), folder=folder, rgb=rgb, mask=mask, K=K, R_cam=R,
                       center_cam=c, dimensions=dims, ann=ann)


def rectify_all(obs: Observation, px_per_cm: float) -> list[RectifiedFace]:
    """Every visible face with enough valid pixels, most frontal first."""
    out = []
    for face, _ in visible_faces(obs.R_cam, obs.center_cam, obs.dimensions):
        r = rectify_face(obs.rgb, obs.mask, obs.K, obs.R_cam, obs.center_cam, obs.dimensions, face, px_per_cm)
        if r.valid.mean() >= tol.MIN_FACE_VALID:
            out.append(r)
    return out


def _rgba(r: RectifiedFace) -> Image.Image:
    rgb = np.round(255 * np.clip(r.image, 0, 1)).astype(np.uint8)
    return Image.fromarray(np.dstack([rgb, np.where(r.valid, 255, 0).astype(np.uint8)]), mode="RGBA")


def _face_info(r: RectifiedFace) -> dict:
    rows, cols = r.valid.shape
    return {"face": r.face, "file": f"face_{r.face}.png", "size_px": [cols, rows],
            "size_cm": [round(cols / r.px_per_cm, 2), round(rows / r.px_per_cm, 2)],
            "valid_fraction": round(float(r.valid.mean()), 4), "cos_view": round(r.cos, 4),
            "source_px_per_px": round(r.source_px_per_px, 3)}


def _scene_sheet(obs: Observation, faces: list[RectifiedFace]) -> Image.Image:
    photo = draw_box(Image.fromarray(obs.rgb), obs.ann["keypoints"], obs.ann.get("bbox2D_tight"))
    tiles = [(obs.name, photo)] + [(f"{r.face} {r.valid.shape[1] / r.px_per_cm:.0f}x{r.valid.shape[0] / r.px_per_cm:.0f}cm",
                                    face_tile(r.image, r.valid)) for r in faces]
    return labelled_row(tiles, height=150)


def run_sides(release: Path, splits: list[str], out: Path | None, px_per_cm: float) -> dict:
    from .evaluate import dump
    from .release_io import load_split

    t0 = time.perf_counter()
    out = Path(out) if out else Path(release) / "analysis" / "sides"
    todo = []
    for split in splits:
        doc = load_split(release, split)
        for ann in doc["annotations"]:
            todo.append((split, ann))
    index, sheets = [], []
    with bar(len(todo), "sides", unit="parcel") as progress:
        for split, ann in todo:
            folder = Path(release) / Path(ann["model"]).parent.parent if "model" in ann else None
            if folder is None or not (folder / ANNOTATIONS).is_file():
                raise AnalysisError(Path(release) / str(ann.get("model")), "scene folder of this annotation not found")
            obs = load_observation(folder)
            faces = rectify_all(obs, px_per_cm)
            dest = out / split / obs.name
            dest.mkdir(parents=True, exist_ok=True)
            for r in faces:
                save_png(_rgba(r), dest / f"face_{r.face}.png")
            entry = {"scene_id": obs.name, "split": split, "category": ann.get("category_name"),
                     "faces": [_face_info(r) for r in faces]}
            dump(entry, dest / "sides.json")
            sheet = _scene_sheet(obs, faces)
            save_png(sheet, dest / "sheet.png")
            sheets.append(sheet)
            index.append(entry)
            progress.update(1)
    if sheets:
        save_png(stack(sheets[:12]), out / "sides.png")
    n_faces = sum(len(e["faces"]) for e in index)
    summary = {"release": str(release), "splits": splits, "px_per_cm": px_per_cm, "parcels": len(index),
               "faces": n_faces, "scenes": index, "seconds": round(time.perf_counter() - t0, 3)}
    dump(summary, out / "sides.json")
    print(f"sides: {n_faces} faces of {len(index)} parcels at {px_per_cm:g} px/cm -> {out} (overview: sides.png)")
    return summary


def compare(a: Observation, b: Observation, px_per_cm: float) -> dict:
    """Per-face change between two observations of one parcel, under the box frame as annotated and
    under its half turn about the vertical axis (the frame's ambiguity); the lower score wins."""
    fa = {r.face: r for r in rectify_all(a, px_per_cm)}
    fb = {r.face: r for r in rectify_all(b, px_per_cm)}
    options = {}
    for mapping, rename in (("as annotated", {f: f for f in HALF_TURN}), ("half turn", HALF_TURN)):
        faces = []
        for face, ra in fa.items():
            rb = fb.get(rename[face])
            if rb is None:
                continue
            img_b, val_b = rb.image, rb.valid
            if mapping == "half turn":
                img_b, val_b = half_turn_image(face, img_b), half_turn_image(face, val_b)
            if img_b.shape != ra.image.shape:  # different box sizes: bring B to A's metric grid
                size = (ra.image.shape[1], ra.image.shape[0])
                img_b = np.asarray(Image.fromarray(np.round(255 * img_b).astype(np.uint8)).resize(size)) / 255.0
                val_b = np.asarray(Image.fromarray(val_b).resize(size, Image.NEAREST))
            res = compare_faces(ra.image, ra.valid, img_b, val_b)
            faces.append({"face": face, "face_b": rename[face], **res, "image_a": ra, "image_b": (img_b, val_b)})
        scored = [f for f in faces if np.isfinite(f["score"])]
        weights = np.array([f["common"].sum() for f in scored], float)
        score = float(np.average([f["score"] for f in scored], weights=weights)) if scored else float("nan")
        options[mapping] = {"faces": faces, "score": score}
    best = min(options, key=lambda k: (math.inf if not np.isfinite(options[k]["score"]) else options[k]["score"]))
    return {"best": best, "options": options}


def run_compare(release: Path | None, ref_a: str, ref_b: str, out: Path | None, px_per_cm: float) -> dict:
    from .evaluate import dump

    fa, fb = scene_folder(release, ref_a), scene_folder(release, ref_b)
    a, b = load_observation(fa), load_observation(fb)
    if out is None:
        root = Path(release) if release else fa.parents[2]
        out = root / "analysis" / "sides" / "compare" / f"{a.name}__{b.name}"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = compare(a, b, px_per_cm)
    chosen = res["options"][res["best"]]
    rows, faces_json = [], []
    for f in chosen["faces"]:
        ra = f["image_a"]
        img_b, val_b = f["image_b"]
        if np.isfinite(f["score"]):
            save_png(change_tile(f["change"], f["common"]), out / f"change_{f['face']}.png")
        rows.append(labelled_row([(f"A {f['face']}", face_tile(ra.image, ra.valid)),
                                  (f"B {f['face_b']}", face_tile(img_b, val_b)),
                                  (f"change {f['score']:.2f}" if np.isfinite(f["score"]) else "not comparable",
                                   change_tile(f["change"], f["common"]))], height=150))
        faces_json.append({k: f[k] for k in ("face", "face_b", "score", "changed_fraction", "common_fraction")})
    header = labelled_row([(f"A {a.name}", draw_box(Image.fromarray(a.rgb), a.ann["keypoints"])),
                           (f"B {b.name}", draw_box(Image.fromarray(b.rgb), b.ann["keypoints"]))], height=200)
    save_png(stack([header] + rows), out / "compare.png")
    dims_rel = float(np.max(np.abs(np.subtract(a.dimensions, b.dimensions)) / np.asarray(a.dimensions)))
    doc = {"a": str(fa), "b": str(fb), "px_per_cm": px_per_cm, "frame_mapping": res["best"],
           "score": chosen["score"], "faces": faces_json,
           "scores_by_mapping": {k: v["score"] for k, v in res["options"].items()},
           "box_size_difference_rel": round(dims_rel, 4),
           "change_unit": "mean |difference| of the two faces' colours after per-face, per-channel normalisation "
                          "(zero mean, unit std over the commonly seen pixels)",
           "changed_threshold": tol.CHANGE_THRESHOLD}
    dump(doc, out / "compare.json")
    note = f" (box sizes differ by {100 * dims_rel:.0f}%: not the same parcel?)" if dims_rel > 0.02 else ""
    print(f"sides --compare: {a.name} vs {b.name}: score {chosen['score']:.3f} over {len(faces_json)} common "
          f"face(s), frame {res['best']}{note} -> {out}")
    return doc
