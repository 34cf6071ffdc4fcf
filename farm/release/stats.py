"""Distribution plots of a release (PNG, matplotlib): do the scenes follow the paper's rules?"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_resolved
from parcel3d.core.config.recipe import Recipe
from parcel3d.core.io.atomic import write_bytes_atomic


def _recipe(release: Path) -> tuple[dict, dict]:
    """(resolved recipe, scene preset) of the release: the target ranges, never hard-coded."""
    from parcel3d.core.io.jsonfile import read_json_object

    recipe = load_resolved(Path(release) / layout.RESOLVED_MANIFEST)
    preset = read_json_object(Path(release) / layout.SCENE_PRESET, "scene preset")
    return recipe, preset


def distributions(records: list[dict], recipe: Recipe, preset: dict) -> dict[str, tuple[np.ndarray, tuple | None, str]]:
    """name -> (values, (lo, hi) target range from the recipe or None, x label)."""
    from parcel3d.core.scenes.resting import SIZES

    specs = [r["spec"] for r in records]
    anns = [r["annotations"][0] for r in records]
    damaged = [s for s in specs if s["target"]["damage"]]
    rel_az = [((s["camera"]["azimuth_deg"] - s["target"]["damage"].get("impact_azimuth_deg", 0) + 180) % 360) - 180
              for s in damaged]
    cam, occ, trunc = preset["camera"], preset["occlusion"], preset["truncation"]
    window = cam["damaged_azimuth_window_deg"]
    d, v = recipe.damage, recipe.decals

    def box_area(r):
        x0, y0, x1, y1 = r["annotations"][0]["bbox2D_tight"]
        return max(0.0, x1 - x0) * max(0.0, y1 - y0) / (r["image"]["width"] * r["image"]["height"])

    return {
        "elevation": (np.array([s["camera"]["elevation_deg"] for s in specs]), tuple(cam["elevation_deg"]),
                      "camera elevation (deg)"),
        "azimuth": (np.array([s["camera"]["azimuth_deg"] for s in specs]), (0, 360), "camera azimuth (deg)"),
        "azimuth_vs_impact": (np.array(rel_az), (-window, window), "damaged: azimuth relative to impact side (deg)"),
        "focal": (np.array([s["camera"]["focal_mm"] for s in specs]), tuple(cam["focal_mm"]),
                  f"focal length (mm, {cam['sensor_mm']:g} mm sensor)"),
        "roll": (np.array([s["camera"]["roll_deg"] for s in specs]), tuple(cam["roll_deg"]), "camera roll (deg)"),
        "dimension_W": (np.array([a["dimensions"][0] for a in anns]), None, "box width W (m)"),
        "dimension_H": (np.array([a["dimensions"][1] for a in anns]), None, "box height H (m)"),
        "dimension_L": (np.array([a["dimensions"][2] for a in anns]), None, "box length L (m)"),
        "visibility": (np.array([a["visibility"] for a in anns]), (1.0 - occ["max"], 1.0),
                       "visible fraction of the target"),
        "truncation": (np.array([a["truncation"] for a in anns]), (0.0, max(trunc["range"]) if trunc["share"] else 0.0),
                       "truncated fraction of the projected box"),
        "box_area": (np.array([box_area(r) for r in records]), None, "target's 2D box / image area"),
        "clipped": (np.array([a.get("clipped_fraction") if a.get("clipped_fraction") is not None else np.nan
                              for a in anns]), (0.0, recipe.release.max_clipped_fraction), "clipped (saturated) pixels per image"),
        "resting_face": (np.array([SIZES.index(s["target"]["resting"]["size"]) for s in specs]), (0, 2),
                         "face down: " + ", ".join(f"{k}={n}" for k, n in enumerate(SIZES))),
        "impact_visible": (np.array([float(s["target"]["damage"]["impact_visible"]) for s in damaged]), (1, 1),
                           "damaged: impact visible (1) or up/down (0)"),
        "distractors": (np.array([len(s["distractors"]) for s in specs]),
                        (preset["distractors"]["min"], preset["distractors"]["max"]), "distractors per scene"),
        "decals": (np.array([len(s["decals"]) for s in specs]), (0, v.logos[1] + 1 + v.fragile[1]),
                   "decals per parcel"),
        "volume_ratio": (np.array([s["target"]["damage"].get("volume_ratio", np.nan) for s in damaged]),
                         d.window, "damaged: volume ratio to the intact box"),
    }


def summary_table(dists: dict) -> list[str]:
    """Markdown rows: each distribution's count, mean, range and share inside its target range."""
    rows = ["| quantity | n | mean | min | max | target range | in range |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, (values, target, _) in dists.items():
        values = np.asarray(values, float)
        values = values[np.isfinite(values)]
        if not values.size:
            rows.append(f"| {name} | 0 | - | - | - | {_range(target)} | - |")
            continue
        inside = f"{100 * np.mean((values >= target[0] - 1e-9) & (values <= target[1] + 1e-9)):.0f}%" if target else "-"
        rows.append(f"| {name} | {values.size} | {values.mean():.3g} | {values.min():.3g} | {values.max():.3g} | "
                    f"{_range(target)} | {inside} |")
    return rows


def _range(target) -> str:
    return f"[{target[0]:g}, {target[1]:g}]" if target else "-"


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


def write_stats(release: Path, records: list[dict], into: Path | None = None) -> list[Path]:
    """One PNG per distribution under ``stats/`` (of ``into``, default the release); deterministic bytes."""
    out = []
    recipe, preset = _recipe(release)
    texture_kinds: dict[str, int] = {}
    for r in records:
        kind = r["spec"]["texture"]["kind"]
        texture_kinds[kind] = texture_kinds.get(kind, 0) + 1
    for name, (values, target, label) in distributions(records, recipe, preset).items():
        path = Path(into or release) / layout.STATS / f"{name}.png"
        write_bytes_atomic(path, _plot(np.asarray(values, float), target, label, name))
        out.append(path)
    codes = np.array([sorted(texture_kinds).index(r["spec"]["texture"]["kind"]) for r in records], float)
    path = Path(into or release) / layout.STATS / "texture_kind.png"
    write_bytes_atomic(path, _plot(codes, None, "texture: " + ", ".join(f"{i}={k}" for i, k in
                                                                        enumerate(sorted(texture_kinds))), "texture"))
    out.append(path)
    return out
