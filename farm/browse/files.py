"""The browse folder's names, formats and small writers (shared by the builder's parts)."""

from __future__ import annotations

import json
import math
import os
import re
import stat
import sys
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.io.atomic import write_bytes_atomic

#: Bump when a picture's drawing changes: every cached thumbnail and overlay is then remade.
BUILD_VERSION = 3
#: Bump when the page's data files change shape (app.js checks it).
DATA_FORMAT = 1
#: ``format`` of data/cache.json: marks a folder this command wrote (and may rewrite and clean).
BROWSE_FORMAT = "parcel3d-browse"
#: What every earlier build wrote at the start of data/index.js (a browse folder made before the marker).
INDEX_PREFIX = b"window.P3D_INDEX="
#: Deepest nesting a record may have (a record is dumped again into record.js).
MAX_DEPTH = 64
THUMB_WIDTH = 192
CHUNK_ROWS = 5000
STATIC = Path(__file__).resolve().parent / "static"
STATIC_FILES = ("index.html", "app.js", "style.css")

# names inside the browse folder
BROWSE_DIR = layout.BROWSE
INDEX_HTML = "index.html"
DATA_DIR = "data"
INDEX_JS = "index.js"
CACHE_JSON = "cache.json"
THUMBS_DIR = "thumbs"
SCENE_DIR = "scene"
RECORD_JS = "record.js"
MASK_PNG = "overlay_mask.png"
DEPTH_PNG = "depth_colour.png"
HEAT_PNG = "damage_heat.png"

_SAFE_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
_ROWS_NAME = re.compile(r"^rows-\d{3,}\.js$")

#: The grid's columns, in the order of each row of data/rows-*.js.
FIELDS = ("id", "split", "damaged", "face", "preset", "vis", "env", "rest", "missing", "th", "model")
#: Columns stored as indices into the index's dictionaries.
DICT_FIELDS = ("split", "face", "preset", "env", "rest", "model")


def _dumps(doc) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def _write(path: Path, data: bytes) -> bool:
    """Write ``data`` atomically unless the file already holds exactly these bytes; True if written."""
    try:
        if path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data:
            return False
    except OSError:
        pass
    write_bytes_atomic(path, data)
    return True


def _warn(text: str) -> None:
    print(f"browse: warning: {text}", file=sys.stderr, flush=True)




def finite_problem(obj) -> str | None:
    """Where ``obj`` (parsed JSON) holds a number that is not finite (1e400 reads as inf), or nests
    deeper than MAX_DEPTH: ``"key.sub[2]"``; None when it can be dumped again as strict JSON."""
    stack = [(obj, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if depth > MAX_DEPTH:
            return f"{where or 'the record'} nests deeper than {MAX_DEPTH} levels"
        if isinstance(value, float) and not math.isfinite(value):
            return f"{where or 'the value'} is not a finite number"
        if isinstance(value, dict):
            stack += [(v, f"{where}.{k}" if where else str(k), depth + 1) for k, v in value.items()]
        elif isinstance(value, list):
            stack += [(v, f"{where}[{i}]", depth + 1) for i, v in enumerate(value)]
    return None


def _head(path: Path, size: int) -> bytes | None:
    """The first ``size`` bytes of a regular file (never blocking on a FIFO), or None."""
    from parcel3d.core.io.safeio import open_regular

    try:
        with open_regular(path, what="file") as fh:
            return fh.read(size)
    except (Parcel3DError, OSError):
        return None


def read_cache(path: Path) -> dict | None:
    """data/cache.json as a dict (None when absent, unreadable or not an object)."""
    from parcel3d.core.io.jsonfile import loads_strict
    from parcel3d.core.io.safeio import read_text

    try:
        doc = loads_strict(read_text(path, max_bytes=256 << 20, what="browse cache"), path, "browse cache")
    except (Parcel3DError, OSError):
        return None
    return doc if isinstance(doc, dict) else None


def is_browse_folder(folder: Path) -> bool:
    """Whether ``folder`` is a browse folder this command wrote: data/cache.json with our ``format``,
    or (folders written before that marker) a data/index.js that starts as every build wrote it."""
    cache = read_cache(folder / DATA_DIR / CACHE_JSON)
    if cache is not None and cache.get("format") == BROWSE_FORMAT:
        return True
    head = _head(folder / DATA_DIR / INDEX_JS, len(INDEX_PREFIX))
    return head == INDEX_PREFIX and (folder / INDEX_HTML).is_file()


def check_out(out: Path, release: Path) -> bool:
    """May the page be written into ``out``? True when ``out`` is new or an empty folder (a new browse
    folder), False when it is an earlier browse folder of this command; ConfigError (one line naming
    ``out``) when it is the release or holds it, is not a folder, lies under a file, or is a
    non-empty folder of something else (its files would be replaced or removed)."""
    out_r, rel_r = Path(out).resolve(), Path(release).resolve()
    if out_r == rel_r or rel_r.is_relative_to(out_r):
        raise ConfigError(out, "--out is the release folder or holds it: choose a folder of its own "
                               f"(default: the release's {BROWSE_DIR}/)")
    try:
        st = os.stat(out_r)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ConfigError(out, f"--out cannot be used: {exc.strerror or exc}") from None
    if st is None:
        if os.path.lexists(out):
            raise ConfigError(out, "--out is a broken link")
        parent = out_r.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise ConfigError(out, f"--out cannot be made: {parent} is not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise ConfigError(out, f"--out cannot be made: {parent} is not writable")
        return True
    if not stat.S_ISDIR(st.st_mode):
        raise ConfigError(out, "--out is not a folder")
    try:
        with os.scandir(out_r) as entries:
            empty = next(entries, None) is None
    except OSError as exc:
        raise ConfigError(out, f"--out cannot be read: {exc.strerror or exc}") from None
    if empty:
        return True
    if is_browse_folder(out_r):
        return False
    raise ConfigError(out, "--out is a non-empty folder that is not a browse page of this command (its files "
                           "would be replaced or removed): choose a new or empty folder")
