"""Groups of near-duplicate picked models and hash-stable train/validation/test splits."""

from __future__ import annotations

import hashlib
import re
import unicodedata

SPLITS = ("train", "validation", "test")


def normalise(text: str) -> str:
    """'Van\\'s  Cereal!' -> 'vans-cereal': accents folded, apostrophes dropped, lower-case slug."""
    folded = unicodedata.normalize("NFKD", text or "").encode("ascii", "ignore").decode("ascii")
    folded = re.sub(r"['\u2019`]", "", folded.lower())
    return re.sub(r"[^a-z0-9]+", "-", folded).strip("-")


def name_stem(name: str) -> str:
    """First word of a GSO model name, which is usually its brand ('Pepsi_Diet_...' -> 'pepsi')."""
    words = [w for w in re.split(r"[_\s\-]+", name or "") if w]
    return normalise(words[0]) if words else "unnamed"


def group_key(brand: str, category: str, name: str) -> str:
    """``brand/category`` of a picked model, falling back to the name stem for the brand."""
    b = normalise(brand) or name_stem(name)
    c = normalise(category) or "uncategorized"
    return f"{b}/{c}"


def unit_hash(seed: int, key: str) -> float:
    """A stable number in [0, 1) from (seed, key); independent of any other model."""
    digest = hashlib.sha256(f"{int(seed)}\x1f{key}".encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") / 2.0 ** 64


def split_for(seed: int, key: str, fractions: dict[str, float]) -> str:
    """Split of ``key`` by cumulative ``fractions`` (train, validation, test order)."""
    u = unit_hash(seed, key)
    total = sum(fractions[s] for s in SPLITS)
    acc = 0.0
    for s in SPLITS:
        acc += fractions[s] / total
        if u < acc:
            return s
    return SPLITS[-1]
