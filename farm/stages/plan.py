"""``python -m farm plan``: asset stages that are missing, then every scene spec of the release."""

from __future__ import annotations

import json
from pathlib import Path

from parcel3d.core import grouping
from parcel3d.core.errors import ConfigError
from parcel3d.core.gso import sha256_file
from parcel3d.core.objio import write_text_atomic
from parcel3d.core.parcel_look import LookPools, load_pools
from parcel3d.core.presets import load_preset
from parcel3d.core.scene_plan import ScenePlanner
from parcel3d.core.spec import spec_hash

from ..progress import bar


def plan_specs(catalog: dict, variants_dir: Path, manifest: dict, damaged_dir: Path | None = None,
               look: LookPools | None = None) -> list[dict]:
    """All scene specs (core.scene_plan), with a progress bar."""
    planner = ScenePlanner(catalog, variants_dir, manifest, damaged_dir, look)
    specs = []
    with bar(len(planner), "plan", unit="scene") as progress:
        for index in range(len(planner)):
            specs.append(planner.scene(index))
            progress.update(1)
    return specs


def write_specs(specs: list[dict], path: Path) -> None:
    write_text_atomic(path, "".join(json.dumps(s, sort_keys=True) + "\n" for s in specs))


def _variants_digest(folder: Path, pattern: str = "*/variants.json") -> str:
    import hashlib

    h = hashlib.sha256()
    for record in sorted(Path(folder).glob(pattern)):
        h.update(record.read_bytes())
    return h.hexdigest()


def write_shards(specs: list[dict], folder: Path, num_shards: int) -> list[Path]:
    """``shard-KKKKK-of-NNNNN.jsonl``: scene i goes to shard i % N (the rule ``render --shard`` uses)."""
    for old in folder.glob("shard-*-of-*.jsonl"):
        old.unlink()
    paths = []
    for k in range(num_shards):
        path = folder / f"shard-{k:05d}-of-{num_shards:05d}.jsonl"
        write_specs(specs[k::num_shards], path)
        paths.append(path)
    return paths


def _look_assets(manifest: dict, assets: Path, workers: int) -> LookPools:
    """Bake the cardboard set and draw the decal artwork where the manifest asks for them and they are missing."""
    t, d = manifest["textures"], manifest["decals"]
    textures_dir = labels_dir = None
    if t["count"] > 0 and t["cardboard_p"] > 0:
        from .textures import run_textures

        textures_dir = assets / "textures"
        summary = run_textures(textures_dir, int(t["count"]), int(manifest["seed"]), int(t["size"]),
                               int(t["samples"]), t["presets"], workers)
        if summary["failed"]:
            raise ConfigError(textures_dir, f"{len(summary['failed'])} cardboard boards failed to bake: "
                                            f"{summary['failed'][0]}")
    if d["logos"][1] > 0 or d["shipping_p"] > 0 or (d["fragile"][1] > 0 and d["fragile_p"] > 0):
        from parcel3d.core.labels import write_label_set

        labels_dir = assets / "labels"
        write_label_set(labels_dir, int(manifest["seed"]))
    return load_pools(textures_dir, labels_dir, t, d)


def run_plan(manifest: dict, out: Path, workers: int, num_shards: int = 1) -> Path:
    """Catalog and variants when missing, then ``OUT/specs/scenes.jsonl``."""
    from .catalog import run_catalog
    from .variants import run_variants

    catalog_path = out / "catalog.json"
    if not catalog_path.is_file():
        run_catalog(manifest["assets"]["gso"], catalog_path, manifest, workers)
    variants_dir = out / "assets" / "scaled"
    run_variants(catalog_path, variants_dir, manifest, workers)
    damaged_dir = out / "assets" / "damaged"
    if manifest["scenes"]["damaged_fraction"] > 0 and manifest["damage"]["per_model"] > 0:
        from .damage import run_damage

        count = manifest["damage"]["per_model"] * sum(m["class"] == "picked" for m in
                                                      json.loads(catalog_path.read_text())["models"])
        run_damage(catalog_path, variants_dir, damaged_dir, manifest["damage"]["preset"], count,
                   int(manifest["seed"]), manifest, workers)
    look = _look_assets(manifest, out / "assets", workers)
    path = out / "specs" / "scenes.jsonl"
    stamp_path = out / "specs" / "plan_stamp.json"
    stamp = {"manifest": spec_hash({k: v for k, v in manifest.items() if k != "_source"}), "num_shards": num_shards,
             "preset": spec_hash(load_preset("scenes", manifest["scenes"]["preset"])),
             "catalog_sha256": sha256_file(catalog_path), "variants_sha256": _variants_digest(variants_dir),
             "damaged_sha256": _variants_digest(damaged_dir, "*/*/damage.json"),
             "textures_sha256": _variants_digest(out / "assets", "textures/textures.json"),
             "labels_sha256": _variants_digest(out / "assets", "labels/labels.json")}
    if path.is_file() and stamp_path.is_file() and json.loads(stamp_path.read_text()) == stamp:
        print(f"plan: up to date ({path})")
        return path
    catalog = json.loads(catalog_path.read_text(encoding="utf-8"))
    specs = plan_specs(catalog, variants_dir, manifest, damaged_dir, look)
    write_specs(specs, path)
    write_shards(specs, path.parent, num_shards)
    resolved = {k: v for k, v in manifest.items() if k != "_source"}
    resolved["scene_preset"] = load_preset("scenes", manifest["scenes"]["preset"])
    write_text_atomic(out / "specs" / "manifest.json", json.dumps(resolved, indent=1, sort_keys=True) + "\n")
    write_text_atomic(stamp_path, json.dumps(stamp, indent=1) + "\n")
    splits = {s: sum(x["split"] == s for x in specs) for s in grouping.SPLITS}
    print(f"plan: {len(specs)} scenes ({', '.join(f'{k} {v}' for k, v in splits.items())}) -> {path}")
    return path
