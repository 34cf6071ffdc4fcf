"""Train / validation / test splits of every asset kind, by a stable hash and fixed quotas.

Each pool (groups of picked models, distractor models, env maps, boards, each label kind) is
ordered by a hash of (seed, kind, key) and cut at the quotas of ``catalog.splits``: every split
with a positive fraction gets at least one asset once the pool has one per such split, and the
counts follow the fractions (largest remainder). Adding one asset moves at most the few assets
next to a cut, never the rest.
"""

from __future__ import annotations

import math

from ..io.hashing import unit_hash
from ..names import SPLITS

#: A marker for assets a user shares across splits (``assets.shared_across_splits``).
SHARED = "shared"


def quotas(n: int, fractions: dict[str, float]) -> dict[str, int]:
    """Items per split for a pool of ``n``: largest remainder, at least one per positive fraction
    when ``n`` allows it."""
    total = sum(fractions[s] for s in SPLITS)
    want = {s: n * fractions[s] / total for s in SPLITS}
    counts = {s: math.floor(want[s]) for s in SPLITS}
    for s in sorted(SPLITS, key=lambda s: (-(want[s] - counts[s]), SPLITS.index(s)))[:n - sum(counts.values())]:
        counts[s] += 1
    positive = [s for s in SPLITS if fractions[s] > 0]
    if n >= len(positive):
        for s in positive:
            while counts[s] == 0:  # take one from the largest split
                donor = max(SPLITS, key=lambda d: (counts[d], -SPLITS.index(d)))
                counts[donor] -= 1
                counts[s] += 1
    return counts


def assign(keys: list[str], seed: int, kind: str, fractions: dict[str, float]) -> dict[str, str]:
    """key -> split for one pool of assets of one kind."""
    order = sorted(set(keys), key=lambda k: (unit_hash(seed, f"{kind}:{k}"), k))
    counts = quotas(len(order), fractions)
    out, i = {}, 0
    for s in SPLITS:
        for key in order[i:i + counts[s]]:
            out[key] = s
        i += counts[s]
    return out


def uses(asset_split: str, scene_split: str) -> bool:
    """Whether an asset of ``asset_split`` may appear in a scene of ``scene_split``."""
    return asset_split == SHARED or asset_split == scene_split
