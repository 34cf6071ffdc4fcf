"""``python -m farm plan``: every asset stage (each keyed by content), the registry, then the specs.

Stages rerun exactly when their inputs' content or their parameters change: the catalog per
model, variants per model, damage per drop, boards per board, the artwork as a set, imports per
file. The registry then lists every asset with its split and hash, and the specs are sampled
from it alone; they are rewritten only when the registry, the recipe or the preset changed.
"""

from __future__ import annotations

from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.assets import registry as reg
from parcel3d.core.io.atomic import write_json_atomic, write_text_atomic
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.io.jsonfile import read_json
from parcel3d.core.io.hashing import content_key, sha256_file
from parcel3d.core.config.manifest import release_manifest
from parcel3d.core.config.recipe import Recipe
from parcel3d.core.names import SPLITS
from parcel3d.core.config.presets import load_preset
from parcel3d.core.assets.roots import Roots
from parcel3d.core.scenes.plan import ScenePlanner
from parcel3d.core.scenes.spec import spec_line

from ..locks import exclusive, live_holders
from ..progress import bar
from ..stage_times import StageClock

#: Bump when the planning logic changes the specs for the same registry and recipe.
PLAN_STAGE = 2


def plan_specs(planner: ScenePlanner) -> list[dict]:
    """All scene specs of a planner, with a progress bar."""
    specs = []
    with bar(len(planner), "plan", unit="scene") as progress:
        for index in range(len(planner)):
            specs.append(planner.scene(index))
            progress.update(1)
    return specs


def write_specs(specs: list[dict], path: Path) -> None:
    write_text_atomic(path, "".join(spec_line(s) for s in specs))


def write_shards(specs: list[dict], out: Path, num_shards: int) -> list[Path]:
    """``shard-KKKKK-of-NNNNN.jsonl``: scene i goes to shard i % N (the rule ``render --shard`` uses)."""
    for old in (out / layout.SPECS).glob("shard-*-of-*.jsonl"):
        old.unlink()
    paths = []
    for k in range(num_shards):
        path = out / layout.shard_name(k, num_shards)
        write_specs(specs[k::num_shards], path)
        paths.append(path)
    return paths


def _check_failures(stage: str, failed: list[str], total: int, recipe: Recipe) -> None:
    """Stop when a stage failed for more than ``plan.max_failed_fraction`` of its items."""
    limit = recipe.plan.max_failed_fraction
    if failed and len(failed) > limit * total:
        raise ConfigError("plan", f"{stage}: {len(failed)} of {total} failed (plan.max_failed_fraction "
                                  f"{limit:g}); first: {failed[0]}")


def _assets(recipe: Recipe, out: Path, workers: int, clock: StageClock) -> tuple[dict, dict]:
    """Run every asset stage (each timed by ``clock``); returns (registry document, per-stage counts)."""
    from .catalog import run_catalog
    from .imports import import_envmaps, import_models
    from .variants import run_variants

    stats = {}
    with clock.stage("catalog"):
        catalog = run_catalog(recipe.assets.gso, out / layout.CATALOG, recipe, workers)
    stats["catalog"] = catalog.pop("_stats")
    if not catalog["models"]:
        raise ConfigError("assets.gso", f"no usable model in the GSO roots ({len(catalog['skipped'])} skipped)")
    if not catalog["summary"]["classes"]["picked"]:
        raise ConfigError("assets.gso", "no model is box-like enough to be picked (see the catalog table)")
    with clock.stage("variants"):
        variants = run_variants(out / layout.CATALOG, out / layout.SCALED, recipe, workers, logs=out)
    _check_failures("variants", variants["failed"], variants["total"], recipe)
    stats["variants"] = {"built": variants["built"], "reused": variants["reused"], "failed": len(variants["failed"])}
    damaged = []
    if recipe.scenes.damaged_fraction > 0 and recipe.damage.per_model > 0:
        from .damage import run_damage

        count = recipe.damage.per_model * catalog["summary"]["classes"]["picked"]
        with clock.stage("damage (drops)"):
            summary = run_damage(out / layout.CATALOG, out / layout.SCALED, out / layout.DAMAGED,
                                 recipe.damage.preset, count, recipe.seed, recipe, workers, logs=out,
                                 mechanisms=dict(recipe.damage.mechanisms))
        _check_failures("damage", summary["failed"], summary["total"], recipe)
        damaged = [{k: v for k, v in r.items() if k not in ("skipped", "timing_s")} for r in summary["records"]]
        stats["damage"] = {"built": summary["built"], "reused": summary["skipped"], "failed": len(summary["failed"])}
    roots = Roots(recipe.assets.gso, out)
    with clock.stage("imports"):
        models, failed = import_models(catalog, roots, out / layout.MODELS)
        _check_failures("distractor import", failed, catalog["summary"]["classes"]["distractor"], recipe)
        envmaps, failed = import_envmaps(recipe.assets.hdri, out / layout.ENVMAPS)
    if failed:  # a broken map is never skipped quietly: the split it was meant for would lose it
        raise ConfigError("assets.hdri", f"{len(failed)} environment map(s) cannot be used: {failed[0]}")
    boards, labels = _look_assets(recipe, out, workers, stats, clock)
    doc = reg.build(catalog=catalog, variants=variants["records"], damaged=damaged, models=models, boards=boards,
                    labels=labels, envmaps=envmaps, seed=recipe.seed,
                    fractions=recipe.catalog.splits.as_dict(), shared=list(recipe.assets.shared_across_splits))
    return doc, stats


def _look_assets(recipe: Recipe, out: Path, workers: int, stats: dict, clock: StageClock
                 ) -> tuple[list[dict], dict | None]:
    """Bake the cardboard set and draw the decal artwork where the recipe asks for them."""
    t, d = recipe.textures, recipe.decals
    boards, labels = [], None
    if t.count > 0 and t.cardboard_p > 0:
        from .textures import run_textures

        with clock.stage("textures (boards)"):
            summary = run_textures(out / layout.TEXTURES, t.count, recipe.seed, t.size, t.samples, list(t.presets),
                                   workers, logs=out)
        _check_failures("textures", summary["failed"], summary["total"], recipe)
        boards = summary["items"]
        stats["textures"] = {"built": summary["baked"], "reused": summary["done"] - summary["baked"],
                             "failed": len(summary["failed"])}
    from .labels import run_labels, wanted

    if wanted(d):
        with clock.stage("labels"):
            labels = run_labels(out / layout.LABELS, recipe.seed)
    return boards, labels


#: The release's folders a plan writes into, and the files it writes: each must be of its kind (or
#: not exist yet), checked before any stage so a stage never runs only for a later write to fail.
PLAN_FOLDERS = (layout.LOGS, layout.LOCKS, layout.SPECS, layout.ASSETS, layout.SCENES, layout.EXTRACTED,
                layout.SCALED, layout.DAMAGED, layout.TEXTURES, layout.LABELS, layout.ENVMAPS, layout.MODELS)
PLAN_FILES = (layout.CATALOG, layout.REGISTRY, layout.SCENES_JSONL, layout.RESOLVED_MANIFEST, layout.SCENE_PRESET,
              layout.PLAN_STAMP)


def check_release_folder(out: Path) -> None:
    """The release folder exists (made if need be), is writable, and nothing of its layout is in the
    way (a file where a folder must be): one line naming the path, before any stage runs."""
    import os

    if out.exists() and not out.is_dir():
        raise ConfigError(out, "is a file, not a release folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(out, f"cannot create the release folder: {exc.strerror or exc}") from None
    for name in PLAN_FOLDERS:
        path = out / name
        if path.exists() and not path.is_dir():
            raise ConfigError(path, "is a file where the release needs a folder (move it away)")
    for name in PLAN_FILES:
        path = out / name
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise ConfigError(path, "is not a regular file where the release writes one (move it away)")
    probe = out / f".write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(out, f"the release folder is not writable: {exc.strerror or exc}") from None


def check_presets(recipe: Recipe) -> dict:
    """Load and check every preset the recipe names (scene, damage, cardboard; shipped or ``user:``)
    before any stage runs; returns the scene preset."""
    from parcel3d.core.damage.drop import check_preset as check_damage_preset

    from .textures import load_presets

    preset = load_preset("scenes", recipe.scenes.preset)
    if recipe.scenes.damaged_fraction > 0 and recipe.damage.per_model > 0:
        check_damage_preset(load_preset("damage", recipe.damage.preset), recipe.damage.preset)
        for name in dict(recipe.damage.mechanisms):
            try:
                check_damage_preset(load_preset("damage", name), name)
            except ConfigError as exc:
                if exc.path is not None:  # the preset file itself is wrong: its own line says where
                    raise
                raise ConfigError(recipe.source, f"'damage.mechanisms' names {name!r}: {exc.problem}") from None
    if recipe.textures.count > 0 and recipe.textures.cardboard_p > 0:
        load_presets(list(recipe.textures.presets))
    return preset


def run_plan(recipe: Recipe, out: Path, workers: int, num_shards: int = 1) -> dict:
    """Asset stages, the registry, then ``OUT/specs/scenes.jsonl`` (and shard files).

    Returns the per-stage counts (``built``/``reused``/``failed``) and whether specs were written.
    """
    from .preflight import preflight

    out = Path(out)
    preset = preflight(recipe, out)  # every problem that needs no work, in one report, before any stage
    with exclusive(out, "plan", f"plan of {out}"):
        renders = live_holders(out, "render-shard-")
        if renders:  # replanning would rewrite the assets and specs a render is reading
            name, holder = renders[0]
            raise ConfigError(out, f"{len(renders)} render(s) running here ({name}: pid {holder.get('pid')} on "
                                   f"{holder.get('host')}); plan after they finish")
        clock = StageClock(out, "plan")
        doc, stats = _assets(recipe, out, workers, clock)
        registry = reg.Registry(out, doc, out / layout.REGISTRY)
        stored = release_manifest(recipe)
        planner = ScenePlanner(registry, recipe, preset)  # checks every split's pools before anything is written
        write_json_atomic(out / layout.REGISTRY, doc)
        stamp = {"stage": PLAN_STAGE, "manifest": content_key(stored), "preset": content_key(preset),
                 "registry": sha256_file(out / layout.REGISTRY), "num_shards": num_shards, "code": sampling_code()}
        path = out / layout.SCENES_JSONL
        stamp_path = out / layout.PLAN_STAMP
        old = _read_stamp(stamp_path)
        if path.is_file() and old.get("stamp") == stamp and old.get("scenes_sha256") == sha256_file(path):
            print(f"plan: up to date ({path})")
            stats["specs"] = {"built": 0, "reused": len(planner)}
            clock.save()
            return stats
        with clock.stage("scene specs"):
            specs = plan_specs(planner)
        write_specs(specs, path)
        write_shards(specs, out, num_shards)
        write_json_atomic(out / layout.RESOLVED_MANIFEST, stored)
        write_json_atomic(out / layout.SCENE_PRESET, preset)
        write_json_atomic(stamp_path, {"stamp": stamp, "scenes_sha256": sha256_file(path)})
        per_split = {s: sum(x["split"] == s for x in specs) for s in SPLITS}
        print(f"plan: {len(specs)} scenes ({', '.join(f'{k} {v}' for k, v in per_split.items())}) -> {path}")
        stats["specs"] = {"built": len(specs), "reused": 0}
        clock.save()
        return stats


def sampling_code() -> str:
    """sha256 of the pure-Python core that draws the specs (every ``core/**/*.py``): after a change to
    how scenes are sampled the plan is drawn again. Specs that come out the same keep their hashes,
    so their renders are reused; only what really changed is rendered again."""
    import hashlib

    import parcel3d.core as core

    h = hashlib.sha256()
    root = Path(core.__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def _read_stamp(path: Path) -> dict:
    """The plan stamp, or {} when there is none or it is unreadable (the plan is then redone)."""
    try:
        stamp = read_json(path, "plan stamp")
    except Parcel3DError:
        return {}
    return stamp if isinstance(stamp, dict) else {}

