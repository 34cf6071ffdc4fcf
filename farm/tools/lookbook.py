"""``python -m farm lookbook``: a contact sheet to judge the cardboard look by eye.

Top rows: the first 12 baked boards. Bottom rows: 6 decorated parcels (3 intact, 3 damaged;
cardboard and original textures alternating, every decal kind forced on) rendered close up
under two environment maps, through the same specs and renderer as a release.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

from parcel3d.core.parcel_look import load_pools
from parcel3d.core.presets import load_preset
from parcel3d.core.scene_plan import env_maps
from parcel3d.core.scene_sampling import damaged_assets, sample_scene, target_assets


#: Every decal kind on every lookbook parcel.
FORCED_DECALS = {"logos": [1, 2], "shipping_p": 1.0, "fragile": [1, 1], "fragile_p": 1.0}


def lookbook_specs(release: Path, manifest: dict, maps: list[str], width: int, height: int, samples: int
                   ) -> list[dict]:
    catalog = json.loads((release / "catalog.json").read_text(encoding="utf-8"))
    assets = release / "assets"
    intact = target_assets(catalog, assets / "scaled")
    damaged = damaged_assets(catalog, assets / "damaged", assets / "scaled")
    preset = copy.deepcopy(load_preset("scenes", "paper"))
    preset["distractors"].update(min=0, max=0)
    preset["camera"].update(elevation_deg=[22.0, 38.0], fill=[0.62, 0.7], focal_mm=[45.0, 50.0], jitter=0.0)
    preset["environment"].update(strength=[1.0, 1.0])
    render = {**manifest["render"], "width": width, "height": height, "samples": samples}
    models = sorted({a.model for a in intact})
    picks = [("intact", [a for a in intact if a.model == models[k * 3 % len(models)]]) for k in range(3)]
    picks += [("damaged", [d]) for d in damaged[:: max(1, len(damaged) // 3)][:3]]
    specs = []
    for k, (kind, pool) in enumerate(picks):
        for m, env in enumerate(maps[:2]):
            textures = {**manifest["textures"], "cardboard_p": 1.0 if k % 2 == 0 else 0.0}
            pools = load_pools(assets / "textures", assets / "labels", textures, FORCED_DECALS)
            spec = sample_scene(index=k, seed=int(manifest["seed"]), split=pool[0].split, targets=pool,
                                distractors=[], envmaps=[env], preset=preset, render=render,
                                damaged=pool if kind == "damaged" else [],
                                damaged_fraction=1.0 if kind == "damaged" else 0.0, pools=pools)
            spec["scene_id"] = f"look_{k}_{m}"
            specs.append(spec)
    return specs


def run_lookbook(release: Path, out: Path, manifest: dict, workers: int, envmaps: list[str],
                 size=(384, 288), samples: int = 32) -> Path:
    from PIL import Image

    from parcel3d.core.preview import contact_sheet
    from parcel3d.core.spec import spec_hash

    from ..render.pool import run_local

    maps = env_maps(envmaps)
    if len(maps) < 2:
        raise SystemExit(f"lookbook: needs two environment maps, found {len(maps)} in {envmaps}")
    if not (release / "assets" / "textures" / "textures.json").is_file():
        raise SystemExit(f"lookbook: {release}/assets/textures has no baked boards; run 'python -m farm plan' first")
    specs = lookbook_specs(release, manifest, maps, *size, samples)
    for s in specs:
        s["hash"] = spec_hash(s)
    (out / "specs").mkdir(parents=True, exist_ok=True)
    lines = [json.dumps(s, sort_keys=True) for s in specs]
    (out / "specs" / "lookbook.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
    run_local([(f"lookbook:{i}", line) for i, line in enumerate(lines)], out, workers, desc="lookbook")
    boards = json.loads((release / "assets" / "textures" / "textures.json").read_text())["items"][:12]
    cells = []
    for b in boards:  # a 4:3 crop of each board, at the renders' scale
        board = Image.open(release / "assets" / "textures" / b["file"]).convert("RGB")
        cells.append(board.crop((0, 0, board.width, board.width * size[1] // size[0])))
    labels = [f"board {b['index']} {b['params']['preset']}" for b in boards]
    for s in specs:
        cells.append(Image.open(out / "scenes" / s["split"] / s["scene_id"] / "rgb.png"))
        labels.append(f"{s['category'].split()[0]} {s['texture']['kind']} {len(s['decals'])} decals, "
                      f"{Path(s['environment']['path']).stem}")
    path = out / "lookbook.png"
    contact_sheet(cells, columns=6, cell_width=size[0], labels=labels).save(path)
    print(f"lookbook: {path}")
    return path
