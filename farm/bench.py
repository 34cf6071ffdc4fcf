"""``make bench``: figures, not pass/fail. Goals are printed next to what was measured."""

from __future__ import annotations

import os
import resource
import shutil
import time
import zipfile
from pathlib import Path

from parcel3d.core.manifest import load_manifest

from .samplepack import build_sample_pack


def _synthetic_gso(pack: Path, root: Path, count: int) -> Path:
    """``count`` models copied round-robin from the sample pack (hard links, renamed)."""
    marker = root / f".complete-{count}"
    if marker.is_file():
        return root
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    sources = sorted(p for p in pack.iterdir() if not p.name.startswith(".") and (p.is_dir() or p.suffix == ".zip"))
    for i in range(count):
        src = sources[i % len(sources)]
        stem = src.name[:-4] if src.suffix == ".zip" else src.name
        name = f"{stem}_copy{i:04d}"
        if src.suffix == ".zip":
            with zipfile.ZipFile(src) as zin, zipfile.ZipFile(root / f"{name}.zip", "w", zipfile.ZIP_DEFLATED) as zout:
                for info in zin.infolist():
                    data = zin.read(info)
                    if info.filename == "metadata.pbtxt":
                        data = data.replace(f'name: "{stem}"'.encode(), f'name: "{name}"'.encode())
                    zout.writestr(info, data)
            continue
        shutil.copytree(src, root / name, copy_function=os.link)
        meta = root / name / "metadata.pbtxt"
        text = meta.read_text().replace(f'name: "{stem}"', f'name: "{name}"')
        meta.unlink()  # break the hard link before rewriting
        meta.write_text(text)
    marker.touch()
    return root


def _peak_rss_mib() -> tuple[float, float]:
    self_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return self_kib / 1024, child_kib / 1024


def bench_catalog(models: int, out: Path, workers: int) -> None:
    from .catalog_cmd import run_catalog

    os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
    pack = build_sample_pack(out / "sample_pack", quiet=True)
    root = _synthetic_gso(pack, out / "gso_synthetic", models)
    manifest = load_manifest(None)
    catalog = out / "catalog.json"
    extracted = out / "extracted"
    shutil.rmtree(extracted, ignore_errors=True)
    t0 = time.perf_counter()
    doc = run_catalog([str(root)], catalog, manifest, workers)
    wall = time.perf_counter() - t0
    faces = sum(m["mesh"]["faces"] for m in doc["models"]) / max(1, len(doc["models"]))
    rss_self, rss_child = _peak_rss_mib()
    print()
    print("== bench: catalog ==")
    print(f"models             {len(doc['models'])} (+{len(doc['skipped'])} skipped), mean {faces:.0f} faces, "
          f"{manifest['catalog']['cuboid']['samples']} samples per surface")
    print(f"workers            {workers} on {os.cpu_count()} cores")
    print(f"wall time          {wall:.1f} s  ({len(doc['models']) / wall:.1f} models/s)   goal: <= 60 s for 1,030 models")
    print(f"per model          {1000 * wall * workers / max(1, len(doc['models'])):.1f} ms of worker time")
    print(f"peak RSS           {rss_self:.0f} MiB main process, {rss_child:.0f} MiB largest worker")
