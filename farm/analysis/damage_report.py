"""``python -m farm damage-report``: quantify every damaged parcel of a release or a damage stage folder."""

from __future__ import annotations

import functools
import re
import sys
import time
from pathlib import Path

import numpy as np

from parcel3d.core.analysis import patterns
from parcel3d.core.analysis.deformation import DamageParams, quantify
from parcel3d.core.io.atomic import write_text_atomic

from ..progress import parallel_map
from ..report import error_line
from .release_io import DamagedModel, damage_folders, load_damaged_model, release_damaged_models


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _quantify_item(item, params: DamageParams, pictures: str):
    """Worker: load (a damage folder) or take (a release model), quantify, draw its heat map."""
    from .pictures import heatmap_picture, save_png

    model = item if isinstance(item, DamagedModel) else load_damaged_model(Path(item))
    q = quantify(model.vertices, model.faces, model.extents, params)
    sig = patterns.signature(model.vertices, model.faces, model.extents)
    picture = save_png(heatmap_picture(model, q), Path(pictures) / f"{_safe(model.name)}.png")
    rec = {"name": model.name, "frame": model.frame, **q.record, "picture": picture.name,
           "source": {k: v for k, v in model.record.items() if k in ("scenes", "model", "volume_ratio", "impact",
                                                                     "impact_face", "preset", "id", "frame")},
           # a damage folder's record names them damage_types, a release annotation's damage types
           "damage_types": list(model.record.get("damage_types") or model.record.get("types") or ["drop"]),
           "signature": [round(float(x), 6) for x in sig]}
    return rec


def run_damage_report(release: Path | None, damage: Path | None, splits: list[str] | None, out: Path | None,
                      params: DamageParams, workers: int) -> tuple[dict, list[str]]:
    from .evaluate import dump
    from .release_io import release_splits

    t0 = time.perf_counter()
    if release is not None:
        splits = splits or release_splits(release)
        items = release_damaged_models(Path(release), splits)
        source = f"release {release} ({', '.join(splits)})"
        out = Path(out) if out else Path(release) / "analysis" / "damage"
    else:
        items = [str(f) for f in damage_folders(Path(damage))]
        source = f"damage folder {damage}"
        out = Path(out) if out else Path(damage) / "analysis"
    pictures = out / "parcels"
    pictures.mkdir(parents=True, exist_ok=True)
    fn = functools.partial(_quantify_item, params=params, pictures=str(pictures))
    records, failed = [], []
    for item, rec, err in parallel_map(fn, items, workers=min(workers, max(1, len(items))), desc="damage-report"):
        if err is not None:
            failed.append(error_line(item.name if isinstance(item, DamagedModel) else item, err))
        else:
            records.append(rec)
    records.sort(key=lambda r: r["name"])
    clusters = patterns.cluster(records, seed=params.seed)
    for rec, lab in zip(records, clusters["labels"]):
        rec["cluster"] = lab
    report = {"source": source, "count": len(records), "failed": failed, "patterns": clusters,
              "summary": _summary(records), "parcels": records, "params": records[0]["params"] if records else None,
              "seconds": round(time.perf_counter() - t0, 3)}
    dump(report, out / "damage_report.json")
    if records:
        _summary_sheet(records, clusters, pictures, out)
    write_text_atomic(out / "damage_report.md", _markdown(report))
    print(f"damage-report: {len(records)} damaged parcels quantified, {len(failed)} failed, "
          f"{clusters['k']} damage pattern(s) -> {out}")
    if records:
        summary = report["summary"]
        print(f"  diversity: spread {summary['spread']:.3f} (mean pairwise distance of deformation signatures), "
              f"pattern spread {summary['pattern_spread']:.3f} (the same, each scaled to unit size); "
              f"mechanisms {', '.join(f'{k} {v}' for k, v in summary['mechanisms'].items())}; regions on "
              f"{', '.join(f'{k} {v}' for k, v in summary['region_locations'].items())}")
    for line in failed:
        print(f"  {line}")
    for line in failed:  # and each on stderr as the one-line error of its input
        print(f"error: {line}", file=sys.stderr)
    return report, failed


def _summary(records: list[dict]) -> dict:
    if not records:
        return {}
    col = lambda k: np.array([r[k] for r in records], float)  # noqa: E731
    out = {}
    for k in ("volume_ratio", "voxel_difference", "deformed_fraction", "deformation_max_m"):
        a = col(k)
        out[k] = {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max())}
    regions = np.array([len(r["regions"]) for r in records])
    out["regions"] = {"mean": float(regions.mean()), "min": int(regions.min()), "max": int(regions.max())}
    locations = [reg["location"] for r in records for reg in r["regions"]]
    out["region_locations"] = {k: locations.count(k) for k in ("face", "edge", "corner")}
    out["spread"] = round(patterns.spread([r["signature"] for r in records]), 6)
    out["pattern_spread"], out["pattern_parcels"] = patterns.pattern_spread([r["signature"] for r in records])
    out["pattern_spread"] = round(out["pattern_spread"], 6)
    types = [t for r in records for t in r["damage_types"]]
    out["mechanisms"] = {t: types.count(t) for t in sorted(set(types))}
    edges = np.round(np.arange(0.70, 1.0001, 0.025), 3)
    counts, _ = np.histogram(np.clip(col("volume_ratio"), edges[0], edges[-1]), bins=edges)
    out["volume_ratio_histogram"] = {"edges": edges.tolist(), "counts": counts.tolist()}
    return out


def _summary_sheet(records, clusters, pictures: Path, out: Path) -> None:
    from parcel3d.core.release.preview import contact_sheet

    from .pictures import save_png

    names = {c["id"]: c["name"] for c in clusters["clusters"]}
    from .release_io import read_image

    images = [read_image(pictures / r["picture"], "parcel picture") for r in records]
    labels = [f"{r['name'][:30]}  vol {r['volume_ratio']:.2f}  {len(r['regions'])} reg  [{names.get(r['cluster'], '')}]"
              for r in records]
    save_png(contact_sheet(images, columns=3, cell_width=480, labels=labels), out / "summary.png")
    _patterns_plot(records, clusters, out / "patterns.png")


def _patterns_plot(records, clusters, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .pictures import save_png

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    labels = np.array(clusters["labels"])
    names = {c["id"]: c["name"] for c in clusters["clusters"]}
    for c in sorted(set(labels.tolist())):
        sel = [r for r, lab in zip(records, labels) if lab == c]
        axes[0].scatter([r["volume_ratio"] for r in sel], [r["voxel_difference"] for r in sel], label=names[c], s=36)
        axes[1].scatter([100 * r["deformation_max_m"] for r in sel], [100 * r["deformed_fraction"] for r in sel], s=36)
    axes[0].set_xlabel("volume ratio (deformed / cuboid)")
    axes[0].set_ylabel("normalised voxel difference")
    axes[1].set_xlabel("deepest deformation (cm)")
    axes[1].set_ylabel("deformed surface (%)")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{len(records)} damaged parcels, {clusters['k']} pattern(s)")
    fig.tight_layout()
    buf_path = path
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    from PIL import Image

    save_png(Image.open(io.BytesIO(buf.getvalue())), buf_path)


def _markdown(report: dict) -> str:
    lines = [f"# Damage report: {report['source']}", "",
             f"{report['count']} damaged parcels, {len(report['failed'])} failed, {report['seconds']:.1f} s. "
             "Deformation = distance of each original-cuboid surface sample to the deformed mesh; regions by "
             "DBSCAN in (x, y, z, distance); voxel difference = (union - intersection) / union.", "",
             "| parcel | volume ratio | voxel diff. | deformed % | max depth cm | regions (location: depth cm, area cm2) | pattern |",
             "|---|---|---|---|---|---|---|"]
    names = {c["id"]: c["name"] for c in report["patterns"]["clusters"]}
    for r in report["parcels"]:
        regs = "; ".join(f"{g['location']}: {100 * g['depth_max_m']:.1f}, {1e4 * g['area_m2']:.0f}" for g in r["regions"])
        lines.append(f"| [{r['name']}](parcels/{r['picture']}) | {r['volume_ratio']:.3f} | {r['voxel_difference']:.3f} | "
                     f"{100 * r['deformed_fraction']:.1f} | {100 * r['deformation_max_m']:.1f} | {regs or '-'} | "
                     f"{names.get(r['cluster'], '')} |")
    lines += ["", "## Damage patterns", "",
              f"k-means on standardised features ({', '.join(report['patterns']['features'])}), k by silhouette "
              f"({report['patterns']['silhouette'] if report['patterns']['silhouette'] == report['patterns']['silhouette'] else 'n/a'}).",
              ""]
    for c in report["patterns"]["clusters"]:
        lines.append(f"- **{c['name']}** ({c['size']}): " + ", ".join(f"{k} {v:.3g}" for k, v in c["centre"].items()))
    summary = report["summary"]
    if summary:
        hist = summary["volume_ratio_histogram"]
        lines += ["", "## Diversity", "",
                  f"- spread **{summary['spread']:.3f}**: the mean pairwise distance between the parcels' deformation "
                  "signatures (distance to the damaged surface at a 4 x 4 grid on each face of the original box, "
                  "over the mean half-edge; each pair in the best of the box's 8 mirror poses: "
                  "`core/analysis/patterns.spread`); larger is more varied",
                  f"- pattern spread **{summary['pattern_spread']:.3f}** over {summary['pattern_parcels']} parcels: the "
                  "same with each signature scaled to unit RMS, so it sees where and how a box is damaged, not how "
                  "much (`patterns.pattern_spread`; parcels with no shape damage left out)",
                  "- mechanisms: " + ", ".join(f"{k} {v}" for k, v in summary["mechanisms"].items()),
                  "- regions on " + ", ".join(f"{k} {v}" for k, v in summary["region_locations"].items()),
                  "- volume ratio: " + ", ".join(f"[{a:.3f}, {b:.3f}) {n}" for a, b, n in
                                                 zip(hist["edges"], hist["edges"][1:], hist["counts"]) if n)]
    if report["failed"]:
        lines += ["", "## Failed", ""] + [f"- {f}" for f in report["failed"]]
    lines += ["", "![summary](summary.png)", "", "![patterns](patterns.png)", ""]
    return "\n".join(lines)
