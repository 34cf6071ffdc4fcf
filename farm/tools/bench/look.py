"""``make bench``: the cardboard look: board bakes and texture painting."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from parcel3d.core.config.manifest import load_recipe

from ...paths import DEMO_RECIPE


def bench_look(out: Path, boards: int = 3, decals: int = 8) -> None:
    """Seconds per baked 1024x1024 board and per decal composited into a real parcel's texture."""
    from parcel3d.core.look.decals import place
    from parcel3d.core.io.objio import read_obj
    from parcel3d.core.look.parcel import read_rgba
    from parcel3d.core.scenes.sampling import target_assets
    from parcel3d.core.look.surface_texture import Decal, face_extents, paint

    from ...stages.plan import run_plan
    from ...stages.textures import run_textures

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    out = Path(out) / "look"
    recipe = load_recipe(DEMO_RECIPE, ["scenes.per_group=1", "scenes.damaged_fraction=0",
                                                "textures.count=0", "decals.shipping_p=0", "decals.logos=[0,0]",
                                                "decals.fragile_p=0"])
    plan = out / "plan"
    run_plan(recipe, plan, 2)
    from parcel3d.core.assets.registry import Registry

    asset = target_assets(Registry.load(plan))[0]
    mesh = read_obj(asset.mesh)
    label_dir = out / "labels"
    from parcel3d.core.look.labels import write_label_set

    write_label_set(label_dir, 0)
    art = read_rgba(str(label_dir / "shipping" / "000.png"))
    shutil.rmtree(out / "boards", ignore_errors=True)
    # one process, all cores: the figure a single board costs
    summary = run_textures(out / "boards", boards, 0, 1024, int(recipe.textures.samples),
                           recipe.textures.presets, workers=1)
    board = read_rgba(str(out / "boards" / "board_0000.png"))[..., :3]
    rng = np.random.default_rng(0)
    placed = []
    while len(placed) < decals:
        w, h = face_extents(asset.extents, "+x")
        rect = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        p = place(rng, rect, 2 / 3, scale_range=(0.3, 0.6))
        if p is not None:
            placed.append(Decal("+x", p, art))
    args = (mesh.vertices, mesh.faces, mesh.uvs, mesh.face_uvs, asset.obb, asset.extents, (1024, 1024))
    timings = {}
    for label, kw in (("cardboard, no decal", {"decals": []}), (f"cardboard, {decals} decals", {"decals": placed})):
        runs = []
        for _ in range(3):  # the fastest of three: decals cost little next to the paint itself
            t0 = time.perf_counter()
            paint(*args, cardboard=board, tile_m=0.6, **kw)
            runs.append(time.perf_counter() - t0)
        timings[label] = min(runs)
    base, with_decals = timings.values()
    print()
    print(f"== bench: cardboard look ({os.cpu_count()} cores) ==")
    secs = np.asarray(summary["seconds"])
    print(f"bake 1024x1024   {secs.mean():.2f} s per board (mean of {len(secs)}, {recipe.textures.samples} "
          f"samples, one process); 230 boards ~ {230 * secs.mean() / 60:.1f} min")
    print(f"paint 1024x1024  {base:.2f} s for {asset.model} ({len(mesh.faces)} faces): cardboard + fill")
    print(f"per decal        {(with_decals - base) / decals * 1000:.0f} ms ({decals} shipping labels on one face)")
