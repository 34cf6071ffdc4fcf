"""The browse folder's names, formats and small writers (shared by the builder's parts)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.io.atomic import write_bytes_atomic

#: Bump when a picture's drawing changes: every cached thumbnail and overlay is then remade.
BUILD_VERSION = 3
#: Bump when the page's data files change shape (app.js checks it).
DATA_FORMAT = 1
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


