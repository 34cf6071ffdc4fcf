"""``python -m farm envmaps``: the project's authored environment maps (procedural rooms, Cycles)."""

from __future__ import annotations

import functools
from pathlib import Path

from ..progress import parallel_map
from ..report import error_line


def _one(kind: str, *, out: str, size: tuple[int, int], samples: int) -> str:
    from parcel3d.bl.envmaps import render_envmap

    path = Path(out) / f"{kind}.exr"
    if not path.is_file():
        render_envmap(kind, path, seed=sorted(_rooms()).index(kind), size=size, samples=samples)
    return str(path)


def _rooms():
    # pure data: the parent must not import bpy before forking its render workers (they would hang)
    from parcel3d.core.envmap_rooms import ROOMS

    return ROOMS


def run_envmaps(out: Path, workers: int, size=(1024, 512), samples: int = 8) -> list[str]:
    fn = functools.partial(_one, out=str(out), size=tuple(size), samples=samples)
    made, errors = [], []
    for kind, path, err in parallel_map(fn, sorted(_rooms()), workers=workers, desc="envmaps", unit="map"):
        (errors.append(error_line(kind, err)) if err else made.append(path))
    print(f"envmaps: {len(made)} equirectangular EXR maps ({size[0]}x{size[1]}) in {out}")
    for e in errors:
        print(f"  {e}")
    return made
