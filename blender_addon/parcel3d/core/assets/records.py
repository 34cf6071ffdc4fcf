"""Stage records: what a finished item of a stage was made from, and what it made.

Each stage writes, last of all, a record holding its ``key`` (a hash of every input's content
and every parameter, and the stage's code version) and the sha256 of every output file. An item
counts as done only when its record has the key the stage computes now *and* every output still
has the recorded content; "the file exists" never counts.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..io.atomic import write_json_atomic
from ..errors import Parcel3DError
from ..io.hashing import sha256_file
from ..io.jsonfile import read_json_object


def output_hashes(folder: os.PathLike | str, names: list[str]) -> dict[str, str]:
    """name -> sha256 of files inside ``folder`` (names relative to it, POSIX separators)."""
    return {n: sha256_file(Path(folder) / n) for n in sorted(set(names))}


def current_record(path: os.PathLike | str, key: str) -> dict | None:
    """The record at ``path`` when it is finished with this ``key`` and its outputs are intact."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        record = read_json_object(path, "stage record")
        if record.get("key") != key or not isinstance(record.get("outputs"), dict):
            return None
        for name, digest in record["outputs"].items():
            if sha256_file(path.parent / name) != digest:
                return None
    except (Parcel3DError, OSError):
        return None
    return record


def write_record(path: os.PathLike | str, record: dict, outputs: list[str]) -> dict:
    """Hash ``outputs`` (relative to the record's folder) into ``record`` and write it last."""
    record = {**record, "outputs": output_hashes(Path(path).parent, outputs)}
    write_json_atomic(path, record)
    return record
