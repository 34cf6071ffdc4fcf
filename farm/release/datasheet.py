"""``DATASHEET.md``: what is in a release, how it was made, and under which licences."""

from __future__ import annotations

import json
from collections import Counter
from importlib import metadata
from pathlib import Path

from parcel3d import __version__
from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.atomic import write_text_atomic
from parcel3d.core.config.devices import describe
from parcel3d.core.io.jsonfile import read_json_object

PACKAGES = ("bpy", "numpy", "scipy", "trimesh", "manifold3d", "OpenEXR", "pillow", "matplotlib")
GSO_ATTRIBUTION = ("Google Scanned Objects, Google LLC (Downs et al., \"Google Scanned Objects: A High-Quality "
                   "Dataset of 3D Scanned Household Items\", ICRA 2022), licensed CC BY 4.0: "
                   "https://creativecommons.org/licenses/by/4.0/")


def _versions() -> list[str]:
    out = []
    for name in PACKAGES:
        try:
            out.append(f"| {name} | {metadata.version(name)} |")
        except metadata.PackageNotFoundError:
            out.append(f"| {name} | not installed |")
    return out


def _distribution_rows(release: Path, records: list[dict]) -> list[str]:
    from .stats import _recipe, distributions, summary_table

    recipe, preset = _recipe(release)
    return summary_table(distributions(records, recipe, preset))


def _shipped(release: Path) -> dict:
    """What the release's registry ships, by kind: source model names, and the other assets' records."""
    from parcel3d.core.assets.registry import Registry

    out: dict = {"models": set(), "env": [], "board": [], "label": []}
    if not (release / layout.REGISTRY).is_file():
        return out
    for asset_id, a in sorted(Registry.load(release).assets.items()):
        if a.get("kind") in ("model", "variant", "damaged") and isinstance(a.get("model"), str):
            out["models"].add(a["model"])
        elif a.get("kind") in out:
            out[a["kind"]].append((asset_id, a))
    return out


def _other_assets(shipped: dict) -> list[str]:
    """Attribution of the assets that are not models: who made them and under which terms."""
    lines = ["", "| asset kind | shipped | origin and licence |", "| --- | --- | --- |"]
    from parcel3d.core.envmaps.rooms import ROOMS

    authored = [(i, a) for i, a in shipped["env"] if i.removeprefix("env:") in ROOMS]
    supplied = [(i, a) for i, a in shipped["env"] if i.removeprefix("env:") not in ROOMS]
    for group, origin in ((authored, "named as the factory's authored rooms (`python -m farm envmaps` renders them "
                                     "from `core/envmaps/rooms.py`; no third-party content)"),
                          (supplied, "supplied by the recipe (`assets.hdri`); the factory records no licence for "
                                     "them: state it here before publishing")):
        if group:
            names = ", ".join(f"{i.removeprefix('env:')} ({a.get('split')})" for i, a in group)
            lines.append(f"| environment maps | {len(group)}: {names} | {origin} |")
    if shipped["board"]:
        lines.append(f"| cardboard boards | {len(shipped['board'])} | baked by the factory's cardboard shader "
                     "(`assets/textures/board_NNNN.json` holds each board's parameters); no third-party content |")
    if shipped["label"]:
        kinds = Counter(a.get("label_kind", "?") for _, a in shipped["label"])
        lines.append(f"| labels and logos | {len(shipped['label'])} "
                     f"({', '.join(f'{k} {n}' for k, n in sorted(kinds.items()))}) | drawn by the factory "
                     "(`python -m farm labels`): invented addresses, barcodes and brand names; no third-party content |")
    return lines if len(lines) > 3 else []


def _damage_rows(release: Path, records: list[dict]) -> list[str]:
    """The damage of the release's damaged targets: what made it, holes and hits, damage masks, and the
    diversity of the damaged models used (the spread of ``farm damage-report``)."""
    from parcel3d.core.analysis.patterns import pattern_spread, signature, spread

    from ..analysis.release_io import load_damaged_model

    damaged = [r for r in records if r["spec"]["target"]["damage"] is not None]
    if not damaged:
        return ["No damaged parcels."]
    types = Counter(t for r in damaged for t in r["spec"]["target"]["damage"]["types"])
    hits = Counter(r["spec"]["target"]["damage"]["hits"] for r in damaged)
    presets = Counter(r["spec"]["target"]["damage"]["preset"] for r in damaged)
    models = sorted({r["spec"]["target"]["asset"] for r in damaged})
    signatures = []
    for asset in models:  # damaged:<model>/<k> -> assets/damaged/<model>/<k>/
        try:
            m = load_damaged_model(release / layout.DAMAGED / asset.removeprefix("damaged:"))
        except (Parcel3DError, OSError, ValueError):  # an unreadable model is validate's finding, not the datasheet's
            continue
        signatures.append(signature(m.vertices, m.faces, m.extents))
    lines = ["| | damaged images |", "| --- | --- |"]
    lines += [f"| made by `{t}` | {n} |" for t, n in sorted(types.items())]
    lines += [f"| {k} hit{'s' * (k > 1)} | {n} |" for k, n in sorted(hits.items())]
    lines += [f"| preset `{p}` | {n} |" for p, n in sorted(presets.items())]
    masked = [a for r in damaged for a in r["annotations"] if a.get("damage_mask_path")]
    if masked:
        share = sum(a["damaged_pixels"] for a in masked) / max(1, sum(a["area"] for a in masked))
        lines.append(f"| damage masks (`damage_mask.png`) | {len(masked)}: {100 * share:.0f}% of the visible "
                     f"damaged parcels' pixels are damaged (> 3 mm off their cuboid, or marked) |")
    lines += ["", f"Diversity: {len(models)} damaged models used, spread {spread(signatures):.3f} (the mean pairwise "
                  f"distance of their deformation signatures), pattern spread {pattern_spread(signatures)[0]:.3f} (the "
                  "same of unit-size signatures: where and how, not how much); the figures of `farm damage-report`, "
                  "see docs/damage.md."]
    return lines


def write_datasheet(release: Path, records: list[dict], into: Path | None = None) -> Path:
    release = Path(release)
    specs = [r["spec"] for r in records]
    counts = Counter((s["split"], s["category"]) for s in specs)
    splits = sorted({s["split"] for s in specs}, key=["train", "validation", "test"].index)
    manifest_path = release / layout.RESOLVED_MANIFEST
    manifest = read_json_object(manifest_path, "resolved manifest") if manifest_path.is_file() else {}
    catalog_path = release / layout.CATALOG
    catalog = {m["name"]: m for m in read_json_object(catalog_path, "catalog")["models"]} \
        if catalog_path.is_file() else {}
    used = sorted({s["target"]["model"] for s in specs} | {d["model"] for s in specs for d in s["distractors"]})
    shipped = _shipped(release)
    used = sorted(set(used) | shipped["models"])  # every model the release ships, used in a scene or not
    blender = sorted({read_json_object(release / layout.scene_dir_rel(s) / layout.COMPLETE, "marker").get("blender", "")
                      for s in specs})
    devices = Counter(describe(a.get("render_device") or {"kind": "cpu"}) for r in records for a in r["annotations"][:1])
    lines = [
        f"# Datasheet: {manifest.get('name', release.name)}",
        "",
        f"Synthetic images of parcels with 3D ground truth (Parcel3D format), made by the Parcel3D factory "
        f"{__version__}. Units are metres. Seed {manifest.get('seed', 'unknown')}.",
        "",
        "## Contents",
        "",
        "| split | normal box | damaged box | images |",
        "| --- | --- | --- | --- |",
    ]
    for split in splits:
        n, d = counts[(split, "normal box")], counts[(split, "damaged box")]
        lines.append(f"| {split} | {n} | {d} | {n + d} |")
    lines += ["", f"Total: {len(specs)} images, one annotated parcel each; Omni3D files `Parcel3D_<split>.json`.", "",
              "## Assets and licences", ""]
    licences = Counter(catalog.get(m, {}).get("license", "unknown") or "unknown" for m in used)
    for licence, n in sorted(licences.items()):
        lines.append(f"- {n} models under: {licence}")
    if any("Creative Commons Attribution" in lic for lic in licences):
        lines += ["", f"Attribution: {GSO_ATTRIBUTION}"]
    lines += ["", "| model | class | licence | copyright |", "| --- | --- | --- | --- |"]
    for m in used:
        e = catalog.get(m, {})
        lines.append(f"| {m} | {e.get('class', '?')} | {e.get('license', '?') or '-'} | {e.get('copyright', '?') or '-'} |")
    lines += _other_assets(shipped)
    envs = sorted({s["environment"].get("asset", "procedural sky") for s in specs})
    shared = manifest.get("assets", {}).get("shared_across_splits", [])
    fractions = manifest.get("catalog", {}).get("splits", {})  # stored sorted by key: name the order here
    lines += ["", "Environment maps: " + ", ".join(e.removeprefix("env:") for e in envs), "",
              "## Splits", "",
              "Every asset kind (model groups, distractors, environment maps, cardboard boards, labels and logos) "
              "is split train / validation / test "
              f"({' / '.join(str(fractions.get(k, 0)) for k in ('train', 'validation', 'test'))}); "
              "a scene of a split uses only assets of that split"
              + (f", except these kinds, shared across splits on purpose: {', '.join(shared)}." if shared else "."),
              "", "## Distributions", "",
              "Sampled and measured per scene, against the target ranges of this release's recipe "
              "(`specs/manifest.json`, `specs/scene_preset.json`); plots in `stats/`.", "",
              *_distribution_rows(release, records), "",
              "## Damage", "", *_damage_rows(release, records), "",
              "## Software", "", f"Blender: {', '.join(b for b in blender if b) or 'unknown'}", "",
              "Render devices: " + ", ".join(f"{d} ({n} images)" for d, n in sorted(devices.items())) + "; pixels "
              "are reproducible per device kind (the same spec on the same kind of device gives the same image)", "",
              "| package | version |", "| --- | --- |", *_versions(), "",
              "## Parameters", "", "The resolved manifest (paper defaults plus this release's changes):", "",
              "```json", json.dumps({k: v for k, v in manifest.items() if k != "_source"}, indent=1), "```", ""]
    path = Path(into or release) / layout.DATASHEET
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path
