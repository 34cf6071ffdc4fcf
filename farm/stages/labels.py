"""``python -m farm labels`` and the plan's label stage: the decal artwork of a release.

Shipping labels with real Code 128 / GS1-128 barcodes, handling (fragile) labels and logos, drawn
by :mod:`parcel3d.core.look.labels` from the seed alone; the set is redrawn only when its key
(seed, counts, drawing code) changed.
"""

from __future__ import annotations

from pathlib import Path

from parcel3d.core.config.recipe import DecalSettings
from parcel3d.core.layout import LABELS_INDEX
from parcel3d.core.look.labels import label_set_is_current, write_label_set


def wanted(decals: DecalSettings) -> bool:
    """Whether a recipe's decal odds put any artwork on a parcel."""
    return decals.logos[1] > 0 or decals.shipping_p > 0 or (decals.fragile[1] > 0 and decals.fragile_p > 0)


def run_labels(out: Path, seed: int, *counts: int) -> dict:
    """Draw (or keep) the label set in ``out``; ``counts`` = (shipping, fragile, logos) or the defaults.
    Returns the set's index (``labels.json``)."""
    out = Path(out)
    same = label_set_is_current(out, seed, *counts)
    index = write_label_set(out, seed, *counts)
    print(f"labels: {len(index['items'])} images ({'unchanged' if same else 'drawn'}) in {out} "
          f"(index: {out / LABELS_INDEX})")
    return index
