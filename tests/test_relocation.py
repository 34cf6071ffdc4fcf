"""Releases by content, not by path (issue "Assets by content"): relocation, machine-path-free
files, deterministic checksums, loud failures."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, write_manifest
from PIL import Image

from parcel3d.core.io import exr

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


def farm(*args, cwd=REPO, timeout=900):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def ok(proc):
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def _checkout_copy(dst: Path) -> Path:
    """The code of this checkout somewhere else (as a second clone would be)."""
    for name in ("farm", "blender_addon", "assets", "recipes"):
        src = REPO / name
        (shutil.copytree(src, dst / name, ignore=shutil.ignore_patterns("__pycache__"))
         if src.is_dir() else shutil.copy2(src, dst / name))
    return dst


def _manifest(path: Path, gso: Path, hdri: Path) -> Path:
    return write_manifest(path, {
        "seed": 5, "assets": {"gso": [str(gso)], "hdri": [str(hdri)]},
        "scenes": {"per_group": 1, "damaged_fraction": 0.0},
        "textures": {"count": 3, "size": 32, "samples": 1, "composite_size": 128},
        "render": {"width": 64, "height": 48, "samples": 1}})


def _envmaps(folder: Path) -> Path:
    """Six tiny equirectangular maps (a sky gradient each), enough for every split."""
    folder.mkdir(parents=True)
    for k in range(6):
        h, w = 16, 32
        y = np.linspace(0, 1, h)[:, None, None]
        rgb = np.broadcast_to((0.4 + 0.2 * y) * np.array([1.0, 0.9 + 0.02 * k, 0.8]), (h, w, 3)).astype(np.float32)
        import OpenEXR

        with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"RGB": np.ascontiguousarray(rgb)}) as f:
            f.write(str(folder / f"sky_{k}.exr"))
    return folder


def _outputs(out: Path) -> dict:
    result = {p.name: p.read_bytes() for p in sorted(out.glob("Parcel3D_*.json"))}
    for folder in sorted((out / "scenes").glob("*/*")):
        rel = folder.relative_to(out).as_posix()
        result[f"{rel}/rgb"] = np.asarray(Image.open(folder / "rgb.png")).tobytes()
        result[f"{rel}/mask"] = (folder / "mask.png").read_bytes()
        result[f"{rel}/depth"] = exr.read_depth(folder / "depth.exr").tobytes()
        result[f"{rel}/annotations"] = (folder / "annotations.json").read_bytes()
    return result


def _machine_paths(release: Path, forbidden: list[Path]) -> list[str]:
    """Every JSON, JSONL and Markdown file of a release that names a machine or checkout path."""
    bad = []
    for p in release.rglob("*"):
        if p.suffix not in (".json", ".jsonl", ".md") or "logs" in p.relative_to(release).parts:
            continue
        text = p.read_text(encoding="utf-8")
        for f in forbidden:
            if str(f) in text:
                bad.append(f"{p.relative_to(release)} names {f}")
        for doc in ([json.loads(l) for l in text.splitlines() if l.strip()] if p.suffix == ".jsonl" else
                    [json.loads(text)] if p.suffix == ".json" else []):
            stack = [doc]
            while stack:
                v = stack.pop()
                if isinstance(v, dict):  # (COCO RLE "counts" are text that may hold any character)
                    stack += [x for k, x in v.items() if k != "counts"]
                elif isinstance(v, list):
                    stack += v
                elif isinstance(v, str) and (v.startswith("/") or v.startswith("out/") or "\\" in v or v[1:3] == ":\\"):
                    bad.append(f"{p.relative_to(release)}: {v!r}")
    return bad


def test_a_release_moves_between_folders_checkouts_and_gso_roots(sample_pack, tmp_path):
    gso_a = tmp_path / "site_a" / "gso"
    shutil.copytree(sample_pack, gso_a)
    maps_a = _envmaps(tmp_path / "site_a" / "hdri")
    a = tmp_path / "site_a" / "release"
    ok(farm("plan", "--manifest", _manifest(tmp_path / "site_a" / "m.json", gso_a, maps_a), "--out", a,
            "--num-shards", "2", "--workers", "2"))
    ok(farm("render", "--out", a, "--shard", 0, "--num-shards", 2))
    hashes = [json.loads(l)["hash"] for l in (a / "specs/scenes.jsonl").read_text().splitlines()]

    # everything moves: the release, the GSO root, the env maps, and the code (another checkout)
    site_b = tmp_path / "site_b"
    site_b.mkdir()
    b = site_b / "rel"
    shutil.move(a, b)
    gso_b, maps_b = site_b / "models", site_b / "maps"
    shutil.move(gso_a, gso_b)
    shutil.move(maps_a, maps_b)
    checkout = _checkout_copy(site_b / "code")
    again = ok(farm("plan", "--manifest", _manifest(site_b / "m.json", gso_b, maps_b), "--out", b, "--num-shards", "2",
                    "--workers", "2", cwd=checkout))
    assert "plan: up to date" in again.stdout and "catalog: 0 scored, 24 unchanged" in again.stdout
    assert [json.loads(l)["hash"] for l in (b / "specs/scenes.jsonl").read_text().splitlines()] == hashes
    ok(farm("render", "--out", b, "--shard", 1, "--num-shards", 2, cwd=checkout))
    ok(farm("release", "--out", b, cwd=checkout))  # merge + validate pass

    # an unmoved run of the same recipe gives the same bytes and pixels, and the same checksums
    c = tmp_path / "site_c" / "release"
    ok(farm("plan", "--manifest", _manifest(tmp_path / "site_c.json", gso_b, maps_b), "--out", c, "--num-shards", "2",
            "--workers", "2"))
    ok(farm("render", "--out", c))
    ok(farm("release", "--out", c))
    assert _outputs(b) == _outputs(c)
    assert (b / "SHA256SUMS").read_bytes() == (c / "SHA256SUMS").read_bytes()
    check = subprocess.run(["sha256sum", "-c", "--quiet", "SHA256SUMS"], cwd=b, capture_output=True, text=True)
    assert check.returncode == 0, check.stdout

    forbidden = [tmp_path, REPO, sample_pack, Path.home()]
    assert _machine_paths(b, forbidden) == []
    assert _machine_paths(c, forbidden) == []
    listed = (b / "SHA256SUMS").read_text()
    assert "logs/" not in listed and "timing" not in listed


def test_damage_and_variants_failures_stop_the_plan(sample_pack, tmp_path):
    users = tmp_path / "presets" / "damage"
    users.mkdir(parents=True)
    (users / "quick.json").write_text(json.dumps({"template": {"cells_longest": 6}, "drop": {"frames": 20}}))
    m = write_manifest(tmp_path / "m.json", {
        "assets": {"gso": [str(sample_pack)]}, "scenes": {"per_group": 1, "damaged_fraction": 0.5},
        "damage": {"per_model": 1, "preset": "user:quick", "volume_min": 0.1, "volume_max": 0.2, "max_retries": 0},
        "textures": {"count": 3, "size": 16, "samples": 1}})
    proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--manifest", str(m), "--out", str(tmp_path / "rel"),
                           "--workers", "2"], cwd=REPO, capture_output=True, text=True, timeout=600,
                          env={**__import__("os").environ, "PARCEL3D_USER_PRESETS": str(tmp_path / "presets")})
    assert proc.returncode == 1
    line = [l for l in proc.stderr.splitlines() if l.startswith("error:")]
    assert len(line) == 1 and line[0].startswith("error: plan: damage: 14 of 14 failed (plan.max_failed_fraction 0)")
    assert "no usable drop after 1 tries" in line[0] and "render-failures" not in line[0]
    assert "damage-failures.log" in line[0]  # the full record of each failure is kept
    assert not (tmp_path / "rel" / "specs" / "scenes.jsonl").exists()  # nothing planned on a broken stage
