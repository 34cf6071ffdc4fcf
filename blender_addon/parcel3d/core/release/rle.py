"""COCO run-length encoding of binary masks: the compressed string format of pycocotools' ``maskApi.c``.

Written out in numpy (tests check it against pycocotools byte for byte) so that the add-on needs
no compiled pycocotools wheel per platform, and because pycocotools' decoder trips numpy 2's
``__array__(copy=...)`` deprecation.
"""

from __future__ import annotations

import numpy as np


def _counts(mask: np.ndarray) -> list[int]:
    """Run lengths of the column-major pixels, starting with a run of zeros (possibly empty)."""
    flat = np.asarray(mask, dtype=bool).T.ravel()
    if flat.size == 0:
        return [0]
    starts = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    counts = np.diff(np.concatenate([[0], starts, [flat.size]])).tolist()
    return [0] + counts if flat[0] else counts


def _to_string(counts: list[int]) -> str:
    out = []
    for i, x in enumerate(counts):
        if i > 2:
            x -= counts[i - 2]
        more = True
        while more:
            c = x & 0x1F
            x >>= 5  # arithmetic shift, as C's on a signed long
            more = x != -1 if c & 0x10 else x != 0
            if more:
                c |= 0x20
            out.append(chr(c + 48))
    return "".join(out)


def _from_string(s: str) -> list[int]:
    counts: list[int] = []
    p = 0
    while p < len(s):
        x, k, more = 0, 0, True
        while more:
            c = ord(s[p]) - 48
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and c & 0x10:
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        counts.append(x)
    return counts


def encode(mask: np.ndarray) -> dict:
    """``{"size": [h, w], "counts": str}`` of a (h, w) bool mask, JSON-ready."""
    h, w = np.shape(mask)
    return {"size": [int(h), int(w)], "counts": _to_string(_counts(mask))}


def decode(rle: dict) -> np.ndarray:
    """(h, w) bool mask of an RLE from :func:`encode`."""
    h, w = (int(v) for v in rle["size"])
    counts = _from_string(rle["counts"])
    if sum(counts) != h * w or min(counts, default=0) < 0:
        raise ValueError(f"RLE counts cover {sum(counts)} pixels, not {h}x{w}")
    values = np.arange(len(counts)) % 2 == 1
    return np.repeat(values, counts).reshape(w, h).T
