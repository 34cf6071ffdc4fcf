"""Reading JSON documents (manifests, presets, catalogs, specs) strictly, with one-line errors.

Strict means: UTF-8 only, no duplicate keys (the last would silently win), no NaN or
Infinity (they are not JSON and break every consumer), regular files within a size limit.
"""

from __future__ import annotations

import json
import os

from ..errors import ConfigError, Parcel3DError
from ..tolerances import MAX_JSON_BYTES
from .safeio import decode_utf8, read_bytes


class _Duplicate(ValueError):
    pass


def _pairs(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _Duplicate(key)
        out[key] = value
    return out


def _constant(name):
    raise ValueError(f"{name} is not a JSON number")


def loads_strict(text: str, source, what: str = "document", allow_nan: bool = False):
    """The JSON value of ``text``; ConfigError naming ``source`` on any deviation from strict JSON
    (``allow_nan``: NaN / Infinity literals pass, for files written by Python's ``json.dump`` whose
    reader checks its numbers itself, e.g. detections)."""
    try:
        return json.loads(text, object_pairs_hook=_pairs, **({} if allow_nan else {"parse_constant": _constant}))
    except _Duplicate as exc:
        raise ConfigError(source, f"{what} has the key {exc.args[0]!r} twice") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(source, f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except ValueError as exc:
        raise ConfigError(source, f"not valid JSON: {exc}") from None
    except RecursionError:
        raise ConfigError(source, "not valid JSON: nested too deeply") from None


def read_json(path: os.PathLike | str, what: str, max_bytes: int = MAX_JSON_BYTES):
    try:
        data = read_bytes(path, max_bytes=max_bytes, what=what)
        text = decode_utf8(data, path, what)
    except Parcel3DError as exc:
        raise ConfigError(exc.path, exc.problem) from None
    return loads_strict(text, path, what)


def read_json_object(path: os.PathLike | str, what: str) -> dict:
    """The JSON object in ``path`` without its ``$comment``; ConfigError naming the file otherwise."""
    data = read_json(path, what)
    if not isinstance(data, dict):
        raise ConfigError(path, f"a {what} must be a JSON object")
    data.pop("$comment", None)
    return data
