"""``python -m farm lookbook``: a contact sheet to judge the cardboard look by eye.

Top rows: the first 12 baked boards. Bottom rows: 6 decorated parcels (3 intact, 3 damaged;
cardboard and original textures alternating, every decal kind forced on) rendered close up
under two environment maps, through the same specs and renderer as a release.
"""

from __future__ import annotations

import dataclasses
import copy
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import ConfigError
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.look.parcel import pools_from_registry
from parcel3d.core.config.presets import load_preset
from parcel3d.core.config.recipe import DecalSettings, Recipe
from parcel3d.core.assets.registry import Registry
from parcel3d.core.scenes.sampling import damaged_assets, sample_scene, target_assets
from parcel3d.core.scenes.spec import spec_line


#: Every decal kind on every lookbook parcel.
FORCED_DECALS = DecalSettings(logos=(1, 2), shipping_p=1.0, fragile=(1, 1), fragile_p=1.0)


def lookbook_specs(release: Path, recipe: Recipe, width: int, height: int, samples: int) -> list[dict]:
    """Specs of the six lookbook parcels, under the release's first two environment maps."""
    registry = Registry.load(release)
    maps = registry.ids("env")[:2]
    if len(maps) < 2:
        raise ConfigError(release, f"the lookbook needs two environment maps in the release, found {len(maps)} "
                                   "(plan with assets.hdri)")
    hashes = {i: a["sha256"] for i, a in registry.assets.items()}
    intact = target_assets(registry)
    damaged = damaged_assets(registry)
    preset = copy.deepcopy(load_preset("scenes", "paper"))
    preset["distractors"].update(min=0, max=0)
    preset["camera"].update(elevation_deg=[22.0, 38.0], fill=[0.62, 0.7], focal_mm=[45.0, 50.0], jitter=0.0)
    preset["environment"].update(strength=[1.0, 1.0])
    render = dataclasses.replace(recipe.render, width=width, height=height, samples=samples)
    models = sorted({a.model for a in intact})
    picks = [("intact", [a for a in intact if a.model == models[k * 3 % len(models)]]) for k in range(3)]
    picks += [("damaged", [d]) for d in damaged[:: max(1, len(damaged) // 3)][:3]]
    specs = []
    for k, (kind, pool) in enumerate(picks):
        for m, env in enumerate(maps):
            textures = dataclasses.replace(recipe.textures, cardboard_p=1.0 if k % 2 == 0 else 0.0)
            # the look's art comes from any split: the lookbook is for the eye, not for training
            pools = pools_from_registry(_all_splits(registry), pool[0].split, textures, FORCED_DECALS)
            spec = sample_scene(index=LOOK_INDEX + 2 * k + m, seed=recipe.seed, split=pool[0].split,
                                targets=pool, distractors=[], envmaps=[env], preset=preset, render=render, settings=recipe.scenes,
                                hashes=hashes, damaged=pool if kind == "damaged" else [],
                                damaged_fraction=1.0 if kind == "damaged" else 0.0, pools=pools)
            specs.append(spec)
    return specs


#: Lookbook scenes get indices no plan reaches, so their folders never collide with a release's.
LOOK_INDEX = 900_000


class _all_splits:
    """A registry view in which every asset is shared across splits."""

    def __init__(self, registry):
        self._r = registry

    def ids(self, kind, split=None):
        return self._r.ids(kind)

    def get(self, asset_id):
        return self._r.get(asset_id)


def run_lookbook(release: Path, out: Path, recipe: Recipe, workers: int, size=(384, 288), samples: int = 32) -> Path:
    from PIL import Image

    from parcel3d.core.release.preview import contact_sheet

    from ..render.pool import run_local

    if not (release / layout.TEXTURES / layout.TEXTURES_INDEX).is_file():
        raise ConfigError(release, "has no baked boards in assets/textures; run 'python -m farm plan' first")
    specs = lookbook_specs(release, recipe, *size, samples)
    (out / layout.SPECS).mkdir(parents=True, exist_ok=True)
    lines = [spec_line(s) for s in specs]
    (out / layout.SPECS / "lookbook.jsonl").write_text("".join(lines), encoding="utf-8")
    run_local([(f"lookbook:{i}", line) for i, line in enumerate(lines)], release, workers, desc="lookbook",
              scenes=out)
    boards = read_json_object(release / layout.TEXTURES / layout.TEXTURES_INDEX, "textures index")["items"][:12]
    cells = []
    for b in boards:  # a 4:3 crop of each board, at the renders' scale
        board = Image.open(release / layout.TEXTURES / b["file"]).convert("RGB")
        cells.append(board.crop((0, 0, board.width, board.width * size[1] // size[0])))
    labels = [f"board {b['index']} {b['params']['preset']}" for b in boards]
    for s in specs:
        cells.append(Image.open(out / layout.scene_dir_rel(s) / layout.RGB))
        labels.append(f"{s['category'].split()[0]} {s['texture']['kind']} {len(s['decals'])} decals, "
                      f"{s['environment']['asset'].removeprefix('env:')}")
    path = out / "lookbook.png"
    contact_sheet(cells, columns=6, cell_width=size[0], labels=labels).save(path)
    print(f"lookbook: {path}")
    return path
