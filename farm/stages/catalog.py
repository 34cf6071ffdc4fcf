"""``python -m farm catalog``: score, classify, group and split every model of some GSO roots.

Incremental by content: a model whose files, parameters and seed match an entry of the
existing catalog keeps that entry; only new or changed models are scored.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

from parcel3d.core.catalog import entry as cat
from parcel3d.core import layout
from parcel3d.core.io.atomic import write_json_atomic
from parcel3d.core.config.recipe import CuboidSettings, Recipe
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.catalog.gso import discover
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.layout import EXTRACTED
from parcel3d.core.assets.roots import Roots
from parcel3d.core.io.safeio import is_inside

from ..progress import parallel_map
from ..report import error_line, log_failure


def _identify(source: Path, *, extract_root: str) -> dict:
    return cat.identify(source, extract_root)


def _score(source: Path, *, extract_root: str, params: CuboidSettings, seed: int) -> dict:
    return cat.catalog_model(source, extract_root=extract_root, params=params, seed=seed)


def load_catalog(path: Path) -> dict:
    doc = read_json_object(path, "catalog")
    if not isinstance(doc.get("models"), list):
        raise ConfigError(path, "not a catalog (no 'models' list)")
    return doc


def _previous(out: Path) -> dict[str, dict]:
    """key -> entry of the catalog already at ``out`` (nothing when absent or unreadable)."""
    if not out.is_file():
        return {}
    try:
        doc = load_catalog(out)
    except Parcel3DError:
        return {}
    return {m["key"]: m for m in doc["models"] if isinstance(m, dict) and "key" in m} \
        if doc.get("version") == cat.CATALOG_VERSION else {}


def check_roots(roots: list[str], source: str = "assets.gso") -> list[str]:
    """Every GSO root must exist: a missing root is a one-line error, never an empty catalog."""
    if not roots:
        raise ConfigError(source, "no GSO roots: pass --gso DIR or set assets.gso in the manifest (python -m farm "
                                  "samplepack --out DIR builds the project's sample pack)")
    for root in roots:
        p = Path(root)
        if not (p.is_dir() or (p.is_file() and p.suffix.lower() == ".zip")):
            raise ConfigError(p, f"GSO root ({source}) is not a folder or a zip")
    return roots


def run_catalog(roots: list[str], out: Path, recipe: Recipe, workers: int, verbose: bool = False) -> dict:
    """Catalog ``roots`` into ``out`` (JSON). Returns the document (with ``_stats``); prints a summary."""
    check_roots(roots)
    out = Path(out)
    params = recipe.catalog.cuboid
    seed = recipe.seed
    fractions = recipe.catalog.splits.as_dict()
    home = out.parent
    home.mkdir(parents=True, exist_ok=True)
    stored = Roots(roots, home)
    sources: list[Path] = []
    skipped: list[dict] = []
    for root in roots:
        try:
            sources += discover(root)
        except Parcel3DError as exc:
            skipped.append({"source": str(root), "error": str(exc)})
    own = [home / d for d in (EXTRACTED, layout.ASSETS, layout.LOGS, layout.SCENES, layout.SPECS, layout.STATS)]
    # OUT inside a GSO root: its own folders are not models
    sources = [s for s in sources if Path(s).resolve() != home.resolve() and not any(is_inside(s, d) for d in own)]
    confined = []
    for source in sources:  # a model folder linked in from outside every root is never read
        try:
            if Path(source).exists():  # a dangling link is reported by the model's loader ("broken link")
                stored.ref(source)
            confined.append(source)
        except Parcel3DError:
            skipped.append({"source": str(source), "error": f"{source}: links outside every GSO root"})
    sources = confined
    extract_root = str(home / EXTRACTED)
    previous = _previous(out)
    reused, to_score, keys = [], [], {}
    for source, ident, err in parallel_map(functools.partial(_identify, extract_root=extract_root), sources,
                                           workers=workers, desc="catalog: identify"):
        if err is not None:
            skipped.append({"source": str(source), "error": error_line(source, err)})
            log_failure(home, "catalog", str(source), err)
            continue
        key = cat.model_key(ident, params, seed)
        keys[str(source)] = key
        old = previous.get(key)
        if old is not None:
            files = {role: {"path": stored.ref(path), "sha256": sha} for role, (path, sha) in ident["files"].items()}
            reused.append(cat.reclassify({**old, "files": files, "source": stored.ref(source)}, params))
        else:
            to_score.append(source)
    entries = list(reused)
    fn = functools.partial(_score, extract_root=extract_root, params=params, seed=seed)
    for source, entry, err in parallel_map(fn, to_score, workers=workers, desc="catalog: score"):
        if err is not None:
            skipped.append({"source": str(source), "error": error_line(source, err)})
            log_failure(home, "catalog", str(source), err)
        else:
            entries.append({**cat.store_paths(entry, stored), "key": keys[str(source)]})
    entries, dupes = _drop_duplicate_names(entries)
    skipped += dupes
    cat.assign_groups_and_splits(entries, seed, fractions)
    shown = [dict(s) for s in skipped]
    for s in skipped:  # the catalog stores no machine paths
        s["error"] = _relative_text(s["error"], stored)
        s["source"] = _relative_text(s["source"], stored)
    doc = cat.build_catalog_document(entries, skipped, seed=seed, params=params, fractions=fractions)
    write_json_atomic(out, doc)
    print(cat.format_table(doc["summary"]))
    if verbose:
        print()
        print(cat.class_scores_table(doc["models"]))
    if shown:
        print(f"\nskipped {len(shown)}:")
        for s in sorted(shown, key=lambda s: s["source"]):
            print(f"  {s['error']}")
    warnings = [f"{e['name']}: {w}" for e in doc["models"] for w in e["warnings"]]
    if warnings:
        print(f"\nwarnings ({len(warnings)}):")
        for w in warnings[:20]:
            print(f"  {w}")
        if len(warnings) > 20:
            print(f"  ... and {len(warnings) - 20} more (see {out})")
    print(f"\ncatalog: {len(to_score)} scored, {len(reused)} unchanged, {len(shown)} skipped -> {out}")
    sys.stdout.flush()
    doc["_stats"] = {"scored": len(to_score), "reused": len(reused), "skipped": len(shown)}
    return doc


def _relative_text(text: str, roots: Roots) -> str:
    """A message with the roots' machine paths replaced by their stored forms."""
    for base, prefix in sorted([(str(b), "gso:") for b in roots.bases] + [(str(roots.home), "")],
                               key=lambda bp: -len(bp[0])):
        text = text.replace(base + "/", prefix).replace(base, prefix.rstrip(":") or ".")
    return text


def _drop_duplicate_names(entries: list[dict]) -> tuple[list[dict], list[dict]]:
    """Keep the first model (by source) of each name; report the others."""
    kept: dict[str, dict] = {}
    dupes = []
    for e in sorted(entries, key=lambda e: e["source"]):
        if e["name"] in kept:
            dupes.append({"source": e["source"],
                          "error": f"{e['source']}: duplicate model name {e['name']!r} (also at {kept[e['name']]['source']})"})
        else:
            kept[e["name"]] = e
    return list(kept.values()), dupes

