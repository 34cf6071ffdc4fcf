"""Groups of near-duplicate picked models (by brand and category); splits live in :mod:`parcel3d.core.assets.splits`."""

from __future__ import annotations

import re
import unicodedata

from ..names import SPLITS  # noqa: F401  (re-exported)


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
