"""Distribution plots of a release (PNG, matplotlib): do the scenes follow the paper's rules?"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from parcel3d.core.atomic import write_bytes_atomic


def _values(records: list[dict]) -> dict[str, tuple[np.ndarray, tuple | None, str]]:
    """name -> (values, (lo, hi) target range or None, x label)."""
    specs = [r["spec"] for r in records]
    anns = [r["annotations"][0] for r in records]
    damaged = [s for s in specs if s["target"]["damage"]]
    rel_az = [((s["camera"]["azimuth_deg"] - s["target"]["damage"].get("impact_azimuth_deg", 0) + 180) % 360) - 180
              for s in damaged]
    return {
        "elevation": (np.array([s["camera"]["elevation_deg"] for s in specs]), (20, 60), "camera elevation (deg)"),
        "azimuth": (np.array([s["camera"]["azimuth_deg"] for s in specs]), (0, 360), "camera azimuth (deg)"),
        "azimuth_vs_impact": (np.array(rel_az), (-30, 30), "damaged: azimuth relative to impact side (deg)"),
        "focal": (np.array([s["camera"]["focal_mm"] for s in specs]), (25, 55), "focal length (mm, 36 mm sensor)"),
        "dimension_W": (np.array([a["dimensions"][0] for a in anns]), None, "box width W (m)"),
        "dimension_H": (np.array([a["dimensions"][1] for a in anns]), None, "box height H (m)"),
        "dimension_L": (np.array([a["dimensions"][2] for a in anns]), None, "box length L (m)"),
        "visibility": (np.array([a["visibility"] for a in anns]), (0.7, 1.0), "visible fraction of the target"),
        "distractors": (np.array([len(s["distractors"]) for s in specs]), (0, 3), "distractors per scene"),
        "decals": (np.array([len(s["decals"]) for s in specs]), (0, 6), "decals per parcel"),
        "volume_ratio": (np.array([s["target"]["damage"].get("volume_ratio", np.nan) for s in damaged]), (0.75, 0.9),
                         "damaged: volume ratio to the intact box"),
    }


def _plot(values: np.ndarray, target, label: str, title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.8, 3.2), dpi=100)
    values = values[np.isfinite(values)] if values.size else values
    if target:
        ax.axvspan(*target, color="#c8e6c9", label="paper's range", zorder=0)
    if values.size:
        discrete = np.allclose(values, np.round(values))
        bins = np.arange(values.min() - 0.5, values.max() + 1.5) if discrete else 20
        ax.hist(values, bins=bins, color="#37474f", zorder=1)
        inside = np.mean((values >= target[0]) & (values <= target[1])) if target else None
        note = f"n = {values.size}" + (f", {100 * inside:.0f}% in range" if inside is not None else "")
    else:
        note = "none in this release"
        ax.text(0.5, 0.5, note, ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel(label)
    ax.set_ylabel("scenes")
    ax.set_title(f"{title}: {note}", fontsize=9)
    if target:
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def write_stats(release: Path, records: list[dict]) -> list[Path]:
    """One PNG per distribution under ``release/stats/``; deterministic bytes."""
    out = []
    texture_kinds: dict[str, int] = {}
    for r in records:
        kind = r["spec"]["texture"]["kind"]
        texture_kinds[kind] = texture_kinds.get(kind, 0) + 1
    for name, (values, target, label) in _values(records).items():
        path = Path(release) / "stats" / f"{name}.png"
        write_bytes_atomic(path, _plot(np.asarray(values, float), target, label, name))
        out.append(path)
    codes = np.array([sorted(texture_kinds).index(r["spec"]["texture"]["kind"]) for r in records], float)
    path = Path(release) / "stats" / "texture_kind.png"
    write_bytes_atomic(path, _plot(codes, None, "texture: " + ", ".join(f"{i}={k}" for i, k in
                                                                        enumerate(sorted(texture_kinds))), "texture"))
    out.append(path)
    return out
