"""Stable hashing: content hashes of files and JSON values, seeds and unit numbers from keys.

Everything that keys work (stage records, asset ids, spec hashes, splits, per-item seeds)
goes through these functions, so the same inputs give the same keys on every machine.
"""

from __future__ import annotations

import hashlib
import json
import os

from .safeio import open_regular


def canonical_json(obj) -> str:
    """JSON with sorted keys and no whitespace: the form that hashes are taken of."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_text(text: str) -> str:
    return sha256_bytes(text.encode("utf-8"))


def content_key(obj) -> str:
    """sha256 of a JSON value's canonical form (a stage key, an asset's content hash, a spec hash)."""
    return sha256_text(canonical_json(obj))


def sha256_file(path: os.PathLike | str, chunk: int = 1 << 20, max_bytes: int | None = None) -> str:
    """sha256 of a regular file (FIFOs, devices and oversized files are one-line errors)."""
    h = hashlib.sha256()
    with open_regular(path, max_bytes=max_bytes, what="file") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def stable_int(text: str) -> int:
    """A 32-bit integer from a string (per-item seeds)."""
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:4], "big")


def unit_hash(seed: int, key: str) -> float:
    """A stable number in [0, 1) from (seed, key); independent of any other key."""
    digest = hashlib.sha256(f"{int(seed)}\x1f{key}".encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") / 2.0 ** 64
