"""Checking merged records against the release format (:mod:`.schema`): one line per problem, naming the
file, the record and the key."""

from __future__ import annotations

import math

from .schema import RECORDS, Key

def _is(value, typ: str) -> bool:
    if typ == "null":
        return value is None
    if typ == "boolean":
        return isinstance(value, bool)
    if typ == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if typ == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return isinstance(value, {"string": str, "array": list, "object": dict}[typ])


def _json_type(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "integer" if isinstance(value, int) else "number" if math.isfinite(value) else "non-finite number"
    return {str: "string", list: "array", dict: "object"}.get(type(value), type(value).__name__)


def _problems(obj, kind: str, path: str = "") -> list[tuple[str, str]]:
    """(what, message) per problem of ``obj`` as a record of ``kind``; what: missing, unknown, type."""
    record = RECORDS[kind]
    if not isinstance(obj, dict):
        return [("type", f"{path[:-1] or kind} is {_json_type(obj)}, not an object")]
    out = []
    for key in record.keys:
        full = f"{path}{key.name}"
        if key.name not in obj:
            if key.required:
                out.append(("missing", f"{full} is missing"))
            continue
        out += _value(obj[key.name], key, full)
    out += [("unknown", f"unknown key {path + name!r}") for name in sorted(set(obj) - {k.name for k in record.keys})]
    return out


def _value(value, key: Key, full: str) -> list[tuple[str, str]]:
    if not any(_is(value, t) for t in key.type_list):
        return [("type", f"{full} has the wrong type ({_json_type(value)}; expected {' or '.join(key.type_list)})")]
    if isinstance(value, dict) and key.items in RECORDS:
        return _problems(value, key.items, f"{full}.")
    if isinstance(value, list):
        return _array(value, key.shape, key.items, full)
    return []


def _array(value: list, shape: tuple, items: str, full: str) -> list[tuple[str, str]]:
    """An array's length at each level of ``shape`` and its innermost elements' type (first problem only)."""
    if shape and shape[0] is not None and len(value) != shape[0]:
        return [("type", f"{full} has length {len(value)}, not {shape[0]}")]
    for i, v in enumerate(value):
        here = f"{full}[{i}]"
        if len(shape) > 1:
            if not isinstance(v, list):
                return [("type", f"{here} has the wrong type ({_json_type(v)}; expected array)")]
            found = _array(v, shape[1:], items, here)
        elif items in RECORDS:
            found = _problems(v, items, f"{here}.")
        elif items and not _is(v, items):
            found = [("type", f"{here} has the wrong type ({_json_type(v)}; expected {items})")]
        else:
            found = []
        if found:
            return found
    return []


def check_record(obj, kind: str, where: str) -> list[str]:
    """Problems of one record (``kind`` of :data:`RECORDS`, nested records included): ``where: key ...`` each."""
    return [f"{where}: {msg}" for _, msg in _problems(obj, kind)]


def malformed(obj, kind: str) -> bool:
    """A required key is missing or a value has the wrong type (unknown keys alone are not malformed)."""
    return any(what != "unknown" for what, _ in _problems(obj, kind))


def outline_problem(dataset, name: str) -> str | None:
    """What is wrong with a merged file's outline (lists of objects with ids), or None."""
    if not isinstance(dataset, dict):
        return f"{name}: not a JSON object"
    for key in ("images", "annotations"):
        if not isinstance(dataset.get(key), list) or not all(isinstance(x, dict) for x in dataset[key]):
            return f"{name}: '{key}' must be a list of objects"
    for k, im in enumerate(dataset["images"]):
        if not isinstance(im.get("id"), int) or isinstance(im.get("id"), bool) or not isinstance(im.get("file_path"), str):
            return f"{name}: images[{k}] needs an integer 'id' and a 'file_path' string"
    for k, ann in enumerate(dataset["annotations"]):
        for key in ("id", "image_id"):
            if not isinstance(ann.get(key), int) or isinstance(ann.get(key), bool):
                return f"{name}: annotations[{k}] needs an integer {key!r}"
    return None


def check_dataset(dataset: dict, name: str) -> list[str]:
    """Every record of a merged file (``name``, e.g. its file name) against the schema: one line per
    problem naming the file, the record (``info``, ``image 3``, ``category 0``, ``annotation 3``) and the key."""
    top = RECORDS["dataset"]
    out = []
    for key in top.keys:
        if key.name not in dataset:
            out.append(f"{name}: {key.name} is missing")
        elif not any(_is(dataset[key.name], t) for t in key.type_list):
            out.append(f"{name}: {key.name} has the wrong type ({_json_type(dataset[key.name])}; expected {key.types})")
    out += [f"{name}: unknown key {k!r}" for k in sorted(set(dataset) - {k.name for k in top.keys})]
    if isinstance(dataset.get("info"), dict):
        out += check_record(dataset["info"], "info", f"{name} info")
    for section, kind in (("images", "image"), ("categories", "category"), ("annotations", "annotation")):
        if isinstance(dataset.get(section), list):
            for k, rec in enumerate(dataset[section]):
                rid = rec.get("id", f"[{k}]") if isinstance(rec, dict) else f"[{k}]"
                out += check_record(rec, kind, f"{name} {kind} {rid}")
    return out


