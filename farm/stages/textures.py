"""``python -m farm textures``: bake the cardboard texture set (seeded, parallel, resumable)."""

from __future__ import annotations

import functools
import time
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.io.atomic import write_json_atomic
from parcel3d.core.look.cardboard import check_preset, sample_parameters
from parcel3d.core.io.hashing import content_key
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.config.presets import load_preset
from parcel3d.core.assets.records import current_record, write_record

from ..progress import parallel_map
from ..report import error_line, log_failure


def load_presets(names: list[str], allow_file: bool = False) -> list[dict]:
    return [check_preset(load_preset("cardboard", n, allow_file), n) for n in names]


#: Bump when a board's pixels change for the same parameters.
TEXTURES_STAGE = 2


def _bake_one(index: int, *, out: str, presets: list[dict], seed: int, size: int, samples: int) -> dict:
    folder = Path(out)
    params = sample_parameters(presets, seed, index)
    record = {"index": index, "seed": seed, "size": size, "samples": samples, "params": params,
              "file": f"board_{index:04d}.png"}
    record["key"] = content_key({"stage": TEXTURES_STAGE, **record})
    sidecar = folder / f"board_{index:04d}.json"
    done = current_record(sidecar, record["key"])
    if done is not None:
        return {**done, "skipped": True}
    from parcel3d.bl.bake import bake_texture

    t0 = time.perf_counter()
    bake_texture(params, size, folder / record["file"], samples)
    return {**write_record(sidecar, record, [record["file"]]), "seconds": round(time.perf_counter() - t0, 3)}


def run_textures(out: Path, count: int, seed: int, size: int, samples: int, preset_names: list[str],
                 workers: int, allow_file: bool = False, logs: Path | None = None) -> dict:
    """Bake boards 0..count-1 into ``out``; write ``out/textures.json`` listing them."""
    presets = load_presets(preset_names, allow_file)
    out.mkdir(parents=True, exist_ok=True)
    fn = functools.partial(_bake_one, out=str(out), presets=presets, seed=int(seed), size=int(size),
                           samples=int(samples))
    done, failed, seconds = [], [], []
    for index, record, err in parallel_map(fn, list(range(count)), workers=workers, desc="textures", unit="board"):
        if err is not None:
            log = log_failure(logs or out, "textures", f"board_{index:04d}", err)
            failed.append(f"{error_line(f'board_{index:04d}', err)} (log: {log})")
            continue
        done.append(record)
        if "seconds" in record:
            seconds.append(record["seconds"])
    done.sort(key=lambda r: r["index"])
    items = [{k: v for k, v in r.items() if k not in ("skipped", "seconds")} for r in done]
    index_doc = {"seed": seed, "size": size, "samples": samples, "presets": preset_names, "items": items}
    write_json_atomic(out / layout.TEXTURES_INDEX, index_doc)
    by_preset = {}
    for r in done:
        by_preset[r["params"]["preset"]] = by_preset.get(r["params"]["preset"], 0) + 1
    mean = f", {sum(seconds) / len(seconds):.2f} s per board" if seconds else ""
    print(f"textures: {len(seconds)} baked, {len(done) - len(seconds)} unchanged, {len(failed)} failed "
          f"({size}x{size}, {', '.join(f'{k} {v}' for k, v in sorted(by_preset.items()))}{mean}) in {out}")
    for f in failed:
        print(f"  {f}")
    return {"baked": len(seconds), "done": len(done), "failed": failed, "seconds": seconds, "items": items,
            "total": count}


def write_sheet(out: Path, limit: int = 24) -> Path:
    """``out/sheet.png``: the first ``limit`` boards, labelled with preset and index."""
    from PIL import Image

    from parcel3d.core.release.preview import contact_sheet

    index = read_json_object(out / layout.TEXTURES_INDEX, "textures index")
    items = index["items"][:limit]
    images = [Image.open(out / r["file"]).convert("RGB") for r in items]
    labels = [f"{r['index']:04d} {r['params']['preset']}" for r in items]
    path = out / "sheet.png"
    contact_sheet(images, columns=6, cell_width=200, labels=labels).save(path)
    return path
