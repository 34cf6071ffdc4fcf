"""The page's data: the grid's rows, each scene's record view, the index and the page itself."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.names import SPLITS

from . import overlays
from .files import CHUNK_ROWS, DATA_DIR, DATA_FORMAT, DEPTH_PNG, DICT_FIELDS, FIELDS, HEAT_PNG, INDEX_HTML, INDEX_JS, MASK_PNG, RECORD_JS, SCENE_DIR, STATIC, STATIC_FILES, THUMBS_DIR, THUMB_WIDTH, _ROWS_NAME, _SAFE_ID, _dumps, _write
from .reading import _file
from .pictures import _outputs

# --- the page's data -----------------------------------------------------------------------------

def _record_view(scene: dict, meta: dict, release: Path) -> dict:
    """What the scene page reads (scene/<id>/record.js): the records, the projected box, the overlays."""
    image, ann = scene["image"], scene["annotation"]
    shown = dict(ann or {})
    seg = shown.get("segmentation")
    if isinstance(seg, dict) and isinstance(seg.get("counts"), str):
        shown["segmentation"] = {"size": seg.get("size"), "counts": f"(COCO RLE, {len(seg['counts'])} characters)"}
    K = image.get("K")
    corners = overlays.projected_corners(ann, K) if ann and K else None

    def box(key):
        b = (ann or {}).get(key)
        return b if isinstance(b, list) and len(b) == 4 and b[0] != -1 else None

    sid = scene["scene_id"]
    files = {"rgb": None if "rgb" in meta["missing"] else image.get("file_path"),
             "mask": f"{SCENE_DIR}/{sid}/{MASK_PNG}" if meta.get("mask") else None,
             "depth": f"{SCENE_DIR}/{sid}/{DEPTH_PNG}" if meta.get("depth") else None,
             "heat": f"{SCENE_DIR}/{sid}/{HEAT_PNG}" if meta.get("heat") else None}
    missing_files = {}
    for kind, key, fallback in (("rgb", "file_path", layout.RGB), ("depth", "depth_file", layout.DEPTH),
                                ("mask", "mask_file", layout.MASK)):
        if kind in meta["missing"]:
            p = _file(release, image, key, fallback, scene["folder"])
            missing_files[kind] = p.relative_to(release).as_posix() if p is not None else str(image.get(key))
    return {"id": sid, "split": scene["split"], "image": image, "annotation": shown, "spec": scene.get("spec", {}),
            "draw": {"corners": corners, "edges": [list(e) for e in overlays.CUBOID_EDGES],
                     "front": overlays.FRONT_EDGES, "proj": box("bbox2D_proj"), "tight": box("bbox2D_tight")},
            "files": files, "mask_ids": meta.get("ids"), "depth_range": meta.get("depth"), "heat": meta.get("heat"),
            "missing": missing_files}


class _Dicts:
    def __init__(self):
        self.values = {k: [] for k in DICT_FIELDS}
        self._index = {k: {} for k in DICT_FIELDS}

    def index(self, field: str, value) -> int:
        value = "" if value is None else str(value)
        table = self._index[field]
        if value not in table:
            table[value] = len(self.values[field])
            self.values[field].append(value)
        return table[value]

    def sorted(self, rows: list[list]) -> tuple[dict, list[list]]:
        """Dictionaries in sorted order (stable options in the page) and the rows renumbered."""
        remap, values = {}, {}
        for field in DICT_FIELDS:
            order = sorted(range(len(self.values[field])), key=lambda i: self.values[field][i])
            if field == "split":
                order = sorted(order, key=lambda i: SPLITS.index(self.values[field][i])
                               if self.values[field][i] in SPLITS else len(SPLITS))
            values[field] = [self.values[field][i] for i in order]
            remap[field] = {old: new for new, old in enumerate(order)}
        cols = {f: FIELDS.index(f) for f in DICT_FIELDS}
        out = []
        for row in rows:
            row = list(row)
            for field, c in cols.items():
                row[c] = remap[field][row[c]]
            out.append(row)
        return values, out


def _row(scene: dict, meta: dict, dicts: _Dicts) -> list:
    ann = scene["annotation"] or {}
    damage = ann.get("damage") or {}
    spec = scene.get("spec") or {}
    vis = ann.get("visibility")
    thumb = meta.get("thumb")
    row = {"id": scene["scene_id"], "split": dicts.index("split", scene["split"]),
           "damaged": 1 if ann.get("category_id") == 1 else 0,
           "face": dicts.index("face", damage.get("impact_face")),
           "preset": dicts.index("preset", damage.get("preset")),
           "vis": round(float(vis), 4) if isinstance(vis, (int, float)) else -1,
           "env": dicts.index("env", spec.get("env", "?")),
           "rest": dicts.index("rest", (spec.get("resting") or {}).get("face", "?")),
           "missing": 1 if "rgb" in meta["missing"] else 0, "th": thumb[1] if thumb else 0,
           "model": dicts.index("model", ann.get("source_model", ""))}
    return [row[f] for f in FIELDS]


def _index_doc(release: Path, out: Path, dicts: dict, rows: list[list], chunks: list[str], sizes: dict) -> dict:
    root = Path(os.path.relpath(release.resolve(), out.resolve())).as_posix()
    return {"format": DATA_FORMAT, "release": release.resolve().name, "root": "" if root == "." else root + "/",
            "count": len(rows), "fields": list(FIELDS), "dicts": dicts, "chunks": chunks,
            "thumb_width": THUMB_WIDTH, "image_size": sizes,
            "legend": {"depth": overlays.gradient(overlays.DEPTH_MAP), "heat": overlays.gradient(overlays.HEAT_MAP),
                       "mask_target": "#%02x%02x%02x" % overlays.TARGET_COLOUR,
                       "mask_distractors": ["#%02x%02x%02x" % c for c in overlays.DISTRACTOR_COLOURS]},
            "scene_dir": SCENE_DIR, "record": RECORD_JS, "thumbs": THUMBS_DIR}


def write_page(out: Path, index: dict, rows: list[list]) -> list[str]:
    """The page's data files, the static files, then index.html; returns the browse-relative names."""
    chunks = [f"{DATA_DIR}/rows-{k:03d}.js" for k in range(max(1, -(-len(rows) // CHUNK_ROWS)))]
    index = {**index, "chunks": chunks}
    for k, name in enumerate(chunks):
        part = rows[k * CHUNK_ROWS:(k + 1) * CHUNK_ROWS]
        _write(out / name, f"P3D_ROWS({k},{_dumps(part)});\n".encode())
    for stale in (out / DATA_DIR).glob("rows-*.js"):
        if _ROWS_NAME.match(stale.name) and f"{DATA_DIR}/{stale.name}" not in chunks:
            stale.unlink()
    _write(out / DATA_DIR / INDEX_JS, f"window.P3D_INDEX={_dumps(index)};\n".encode())
    for name in STATIC_FILES[1:]:
        _write(out / name, (STATIC / name).read_bytes())
    scripts = "\n".join(f'<script src="{src}"></script>' for src in
                        [f"{DATA_DIR}/{INDEX_JS}", "app.js"] + chunks)
    html = (STATIC / STATIC_FILES[0]).read_text(encoding="utf-8").replace("<!--DATA-->", scripts)
    _write(out / INDEX_HTML, html.encode("utf-8"))
    return [f"{DATA_DIR}/{INDEX_JS}", *chunks, *STATIC_FILES]


def _clean(out: Path, metas: dict[str, dict]) -> None:
    """Remove thumbnails and scene folders of scenes no longer in the release, and stale overlays."""
    thumbs = out / THUMBS_DIR
    wanted = {f for m in metas.values() for f in _outputs(m) if f.startswith(THUMBS_DIR + "/")}
    if thumbs.is_dir():
        for p in thumbs.iterdir():
            if p.is_file() and f"{THUMBS_DIR}/{p.name}" not in wanted:
                p.unlink()
    scene_root = out / SCENE_DIR
    if scene_root.is_dir():
        for folder in scene_root.iterdir():
            if not folder.is_dir() or not _SAFE_ID.match(folder.name):
                continue
            meta = metas.get(folder.name)
            if meta is None:
                shutil.rmtree(folder, ignore_errors=True)
                continue
            keep = {Path(f).name for f in _outputs(meta) if f.startswith(SCENE_DIR + "/")} | {RECORD_JS}
            for p in folder.iterdir():
                if p.is_file() and p.name not in keep:
                    p.unlink()


