"""Several impacts on one parcel: a ``sequence`` preset draws 2-4 hits, each a preset of its own
(a drop, a crush or an impact), simulated one after the other on the same board.

Each hit starts from the shape the previous one left: the cloth's rest shape is that dented board
(so earlier dents stay, as board keeps its creases) and its pressure keeps that volume. A hit's
volume window applies to what that hit takes from the volume it started with; the record keeps
each hit's own ratio and the cumulative one. Punctures are torn after the last hit, in order.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..io.hashing import stable_int


def hit_presets(preset: dict, source=None) -> dict[str, dict]:
    """Every preset a ``sequence`` preset may draw, loaded and checked, with the sequence's own
    template (one board for all hits); ``{}`` for another mechanism. One-line errors name the key."""
    from ..config.presets import load_preset
    from .drop import check_preset

    if preset.get("mechanism") != "sequence":
        return {}
    where = source or preset.get("_name")
    out = {}
    for name in preset["sequence"]["presets"]:
        try:
            hit = load_preset("damage", name)
        except ConfigError as exc:
            raise ConfigError(where, f"'sequence.presets' names {name!r}: {exc.problem}") from None
        if hit.get("mechanism") in ("sequence", "surface"):
            raise ConfigError(where, f"'sequence.presets' names {name!r}, a {hit['mechanism']} preset (a hit is one "
                                     f"drop, crush or impact)")
        hit["template"] = dict(preset["template"])
        out[name] = check_preset(hit, f"{where} (its hit preset {name!r})")
    if not out:
        raise ConfigError(where, "'sequence.presets' names no preset to draw the hits from")
    return out


def draw_hits(preset: dict, item_seed: int) -> list[str]:
    """The presets of one parcel's hits, in order: their number within ``sequence.hits``, each drawn
    uniformly from ``sequence.presets`` with a seed from the parcel's."""
    rng = np.random.default_rng([int(item_seed), 11])
    lo, hi = preset["sequence"]["hits"]
    names = list(preset["sequence"]["presets"])
    return [names[int(rng.integers(len(names)))] for _ in range(int(rng.integers(lo, hi + 1)))]


def hit_seed(item_seed: int, hit: int) -> int:
    """The seed of hit ``hit``: the parcel's own for the first (a single mechanism is a one-hit run)."""
    return int(item_seed) if hit == 0 else stable_int(f"{item_seed}:hit:{hit}")
