"""Build the browse page of a release: ``OUT/browse/index.html`` and the files beside it.

What is written (all under the browse folder, default ``<release>/browse``)::

    index.html            the page (from static/index.html), written last
    app.js, style.css     the page's code and style (copied from static/)
    data/index.js         the grid's index: one row per scene (split, category, damage, visibility,
                          env map, resting face...), with dictionaries for the repeated strings
    data/rows-NNN.js      the rows, CHUNK_ROWS scenes a file
    data/cache.json       what each scene's pictures were made from (not read by the page); its
                          ``format`` marks the folder as a browse folder (see below)
    thumbs/<scene>.jpg    thumbnails, THUMB_WIDTH pixels wide
    scene/<scene>/        record.js (the record, its projected box), overlay_mask.png, depth_colour.png,
                          damage_heat.png (damaged targets)

Every data file is a script that hands its JSON to the page (``window.P3D_...``): a page opened from
``file://`` cannot ``fetch()`` in Chromium. The page reads the release's own ``rgb.png`` files through
a relative path, so the browse folder works wherever the release is mounted, as long as it stays beside
it. Same release, same bytes: no times, no absolute paths, sorted keys, fixed encoders. A scene's
pictures are remade only when its ``_complete.json`` changed (its sha256 keys them), one of its
rgb / depth / mask files changed (their size and mtime_ns are in the key), the record's size, K, box
or target id changed, or BUILD_VERSION did; every file is written atomically and only when its bytes
change.

The folder is cleaned (thumbnails, scene folders and row files of scenes no longer there are removed),
so the page is written only into a new or empty folder, or one an earlier build wrote (data/cache.json
with ``"format": "parcel3d-browse"``, or a data/index.js as every build wrote it); anything else, the
release itself or a folder holding it is refused before anything is written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import ConfigError, Parcel3DError

from .files import (BROWSE_DIR, BROWSE_FORMAT, BUILD_VERSION, CACHE_JSON, DATA_DIR, INDEX_HTML, RECORD_JS, SCENE_DIR,
                    THUMB_WIDTH, _dumps, _warn, _write, check_out, finite_problem, read_cache)
from .reading import _file, _spec_summary, read_scenes
from .pictures import _scene_key, scene_pictures
from .page_data import _Dicts, _clean, _index_doc, _record_view, _row, write_page


def _cache_doc(scenes: dict) -> bytes:
    return (json.dumps({"format": BROWSE_FORMAT, "version": BUILD_VERSION, "scenes": scenes}, sort_keys=True,
                       indent=0, allow_nan=False) + "\n").encode()


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _valid_entry(entry, sid: str) -> bool:
    """Whether a cache entry is what an earlier build wrote for scene ``sid`` (a hand-edited or
    damaged cache.json is ignored, and the scene drawn again)."""
    if not isinstance(entry, dict) or not isinstance(entry.get("key"), str) or not isinstance(entry.get("meta"), dict):
        return False
    meta = entry["meta"]
    thumb, depth, heat, ids = meta.get("thumb"), meta.get("depth"), meta.get("heat"), meta.get("ids", [])
    return (meta.get("scene_id") == sid and meta.get("missing") == [] and isinstance(meta.get("mask"), bool)
            and (thumb is None or (isinstance(thumb, list) and len(thumb) == 2
                                   and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in thumb)))
            and (depth is None or (isinstance(depth, list) and len(depth) == 2 and all(map(_number, depth))))
            and (heat is None or (isinstance(heat, dict) and all(map(_number, heat.values()))))
            and isinstance(ids, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in ids)
            and finite_problem(meta) is None)


def _read_cache(path: Path) -> dict[str, dict]:
    """The usable entries of data/cache.json by scene id ({} when absent, of another build version
    or malformed: those scenes are drawn again)."""
    doc = read_cache(path)
    if doc is None or doc.get("version") != BUILD_VERSION or not isinstance(doc.get("scenes"), dict):
        return {}
    return {sid: entry for sid, entry in doc["scenes"].items() if _valid_entry(entry, sid)}


def build_browser(release: Path, out: Path | None = None, workers: int | None = 1) -> Path:
    """Write the browse page of ``release`` into ``out`` (default ``<release>/browse``); returns the
    path of its ``index.html``. ``out`` must be new, empty or an earlier browse folder (ConfigError
    otherwise, before anything is written). A scene whose rgb.png is missing or unreadable is one
    warning line and is shown as missing; a missing depth or mask only loses that overlay; a scene
    whose records are malformed is one warning and is left out."""
    from ..progress import default_workers, parallel_map

    release = Path(release)
    if not release.is_dir():
        raise ConfigError(release, "is not a release folder")
    out = Path(out) if out is not None else release / BROWSE_DIR
    fresh = check_out(out, release)
    left_out: list[str] = []
    scenes = read_scenes(release, left_out)
    cache_path = out / DATA_DIR / CACHE_JSON
    if fresh:  # mark the folder ours first: an interrupted first build can be run again
        _write(cache_path, _cache_doc({}))
    cache = {} if fresh else _read_cache(cache_path)
    from parcel3d.core.io.jsonfile import read_json_object

    jobs = []
    for s in scenes:
        folder, image, ann = s["folder"], s["image"], s["annotation"] or {}
        spec = None
        if folder is not None and (folder / layout.ANNOTATIONS).is_file():
            try:
                spec = read_json_object(folder / layout.ANNOTATIONS, "scene annotations").get("spec")
            except Parcel3DError as exc:
                _warn(f"{exc}; env map and resting face of {s['scene_id']} unknown")
        s["spec"] = _spec_summary(spec)
        problem = finite_problem(s["spec"])
        if problem:
            _warn(f"{folder / layout.ANNOTATIONS}: spec: {problem}; env map and resting face of {s['scene_id']} unknown")
            s["spec"] = {}
        sources = {k: (str(p) if p is not None else None) for k, p in (
            ("rgb", _file(release, image, "file_path", layout.RGB, folder)),
            ("depth", _file(release, image, "depth_file", layout.DEPTH, folder)),
            ("mask", _file(release, image, "mask_file", layout.MASK, folder)))}
        drawn = {"width": image["width"], "height": image["height"], "K": image["K"], "target": s["target_id"],
                 "damaged": ann.get("category_id") == 1 and not ann.get("behind_camera"),
                 "box": ann.get("bbox3D_cam")}
        jobs.append({"scene_id": s["scene_id"], "out": str(out), "sources": sources,
                     "key": _scene_key(folder, sources, drawn), "cached": cache.get(s["scene_id"]),
                     "thumb_width": THUMB_WIDTH, "target_id": s["target_id"], "width": image["width"],
                     "height": image["height"], "K": image["K"], "damaged": drawn["damaged"], "box": drawn["box"]})
    results: dict[str, dict] = {}
    failures: dict[str, str] = {}
    workers = default_workers() if workers is None else max(1, int(workers))
    for job, result, error in parallel_map(scene_pictures, jobs, workers=min(workers, max(1, len(jobs))),
                                           desc="browse", unit="scene"):
        if error is not None:
            failures[job["scene_id"]] = " ".join(str(error).split()) or type(error).__name__
        else:
            results[job["scene_id"]] = result
    made = reused = 0
    metas: dict[str, dict] = {}
    new_cache: dict[str, dict] = {}
    for s in scenes:
        sid = s["scene_id"]
        result = results.get(sid)
        if result is None:
            _warn(f"{s['folder'] or sid}: {failures.get(sid, 'not processed')}; scene {sid} is shown as missing")
            result = {"meta": {"scene_id": sid, "thumb": None, "mask": False, "depth": None, "heat": None,
                               "missing": ["depth", "mask", "rgb"]}, "key": None, "warnings": [], "reused": False}
        for w in result["warnings"]:
            _warn(w)
        metas[sid] = result["meta"]
        reused += result["reused"]
        made += not result["reused"]
        if result["key"]:
            new_cache[sid] = {"key": result["key"], "meta": result["meta"]}
    dicts = _Dicts()
    rows = []
    sizes: dict[str, int] = {}
    for s in scenes:
        meta = metas[s["scene_id"]]
        view = _record_view(s, meta, release)
        _write(out / SCENE_DIR / s["scene_id"] / RECORD_JS, f"P3D_SCENE({_dumps(view)});\n".encode())
        rows.append(_row(s, meta, dicts))
        size = f"{s['image'].get('width')}x{s['image'].get('height')}"
        sizes[size] = sizes.get(size, 0) + 1
    _clean(out, metas)
    values, rows = dicts.sorted(rows)
    _write(cache_path, _cache_doc(new_cache))
    write_page(out, _index_doc(release, out, values, rows, [], sizes), rows)
    missing = sum(1 for m in metas.values() if "rgb" in m["missing"])
    index = out / INDEX_HTML
    print(f"browse: {len(scenes)} scenes ({made} drawn, {reused} reused"
          + (f", {missing} shown as missing" if missing else "")
          + (f"; {len(left_out)} left out: malformed or unreadable records, see the warnings" if left_out else "")
          + f") -> {index}")
    return index
