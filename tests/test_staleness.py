"""Stages keyed by content: a change reruns exactly the stages that depend on it, and the release then
equals a fresh plan with that setting (issue "Assets by content")."""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, write_manifest

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

PICKED = ("Kornblume_Honey_Flakes_500g", "Polar_Fizz_Cola_12_Pack", "Brightwave_Router_AX3000")
DISTRACTORS = ("Sunny_Day_Mug_Yellow", "Frosty_Snowman_Figurine", "Quackers_Rubber_Duck")
PATTERNS = {
    "catalog": r"catalog: (\d+) scored, (\d+) unchanged",
    "variants": r"variants: (\d+) models built, (\d+) unchanged",
    "damage": r"damage: (\d+) built, (\d+) already done",
    "textures": r"textures: (\d+) baked, (\d+) unchanged",
    "models": r"imports: \d+ distractor models \((\d+) linked in, (\d+) unchanged",
    "envmaps": r"imports: \d+ environment maps \((\d+) linked in, (\d+) unchanged",
}


def _maps(folder: Path, tint: float = 0.0) -> Path:
    import OpenEXR

    folder.mkdir(parents=True, exist_ok=True)
    for k in range(3):
        rgb = np.full((8, 16, 3), 0.4 + 0.1 * k + (tint if k == 0 else 0.0), np.float32)
        with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"RGB": rgb}) as f:
            f.write(str(folder / f".room_{k}.tmp.exr"))
        os.replace(folder / f".room_{k}.tmp.exr", folder / f"room_{k}.exr")  # a new file, as editors save
    return folder


@pytest.fixture(scope="module")
def site(sample_pack, tmp_path_factory):
    """A small GSO root (3 boxes in 3 groups, 3 distractors), 3 env maps, user presets."""
    root = tmp_path_factory.mktemp("stale")
    for name in PICKED + DISTRACTORS:
        shutil.copytree(sample_pack / name, root / "gso" / name)
    _maps(root / "maps")
    presets = root / "presets"
    (presets / "damage").mkdir(parents=True)
    (presets / "cardboard").mkdir()
    (presets / "damage" / "quick.json").write_text(json.dumps({"template": {"cells_longest": 8}}))
    (presets / "cardboard" / "board.json").write_text(json.dumps({"tint_hue": [0.07, 0.09]}))
    return root


def _plan(site: Path, manifest: dict, out: Path) -> dict:
    path = write_manifest(out.parent / f"{out.name}.json", manifest)
    proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--manifest", str(path), "--out", str(out),
                           "--workers", "2"], cwd=REPO, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "PARCEL3D_USER_PRESETS": str(site / "presets")})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    counts = {}
    for stage, pattern in PATTERNS.items():
        m = re.search(pattern, proc.stdout)
        assert m, (stage, proc.stdout[-2000:])
        counts[stage] = (int(m.group(1)), int(m.group(2)))  # (rerun, unchanged)
    counts["specs"] = "up to date" if "plan: up to date" in proc.stdout else "written"
    return counts


def _files(release: Path) -> dict[str, str]:
    """sha256 of every file the planned release consists of (what SHA256SUMS would list)."""
    from farm.release.commands import Plan, release_files
    from parcel3d.core.io.hashing import sha256_file

    return {rel: sha256_file(release / rel) for rel in release_files(release, Plan(release))}


def test_each_change_reruns_exactly_its_dependent_stages(site, tmp_path):
    base = {"seed": 3, "assets": {"gso": [str(site / "gso")], "hdri": [str(site / "maps")]},
            "variants": {"per_model": 2},
            "scenes": {"per_group": 2, "damaged_fraction": 0.5},
            "damage": {"per_model": 1, "preset": "user:quick", "max_retries": 8},
            "textures": {"count": 3, "size": 16, "samples": 1, "presets": ["user:board"]},
            "decals": {"logos": [0, 0], "shipping_p": 0.0, "fragile": [0, 0], "fragile_p": 0.0},
            "render": {"width": 64, "height": 48, "samples": 1}}
    out = tmp_path / "rel"
    first = _plan(site, base, out)
    assert first["catalog"] == (6, 0) and first["variants"] == (3, 0) and first["damage"] == (3, 0)
    assert first["textures"] == (3, 0) and first["envmaps"] == (3, 0) and first["specs"] == "written"
    assert _plan(site, base, out) == {"catalog": (0, 6), "variants": (0, 3), "damage": (0, 3), "textures": (0, 3),
                                      "models": (0, 3), "envmaps": (0, 3), "specs": "up to date"}

    def damage_preset(height):
        (site / "presets" / "damage" / "quick.json").write_text(json.dumps({"template": {"cells_longest": 8},
                                                                           "drop": {"height_m": height}}))

    def board_preset(hue):
        (site / "presets" / "cardboard" / "board.json").write_text(json.dumps({"tint_hue": hue}))

    manifest = copy.deepcopy(base)
    changes = [
        # (what changes, how, stages that must rerun (all items), stages that must not)
        ("seed", lambda m: m.update(seed=4), {"catalog", "variants", "damage", "textures"}),
        ("a catalog threshold", lambda m: m.setdefault("catalog", {}).setdefault("cuboid", {}).update(
            picked_chamfer_max=0.09), set()),
        ("the variant factor range", lambda m: m["variants"].update(scale_high=1.7), {"variants", "damage"}),
        ("a damage preset value", lambda m: damage_preset([0.7, 1.1]), {"damage"}),
        ("a board parameter", lambda m: board_preset([0.075, 0.085]), {"textures"}),
        ("an env map", lambda m: _maps(site / "maps", tint=0.2), {"envmaps:1"}),
    ]
    for what, change, reruns in changes:
        change(manifest)
        got = _plan(site, manifest, out)
        for stage in ("catalog", "variants", "damage", "textures", "models", "envmaps"):
            rerun, unchanged = got[stage]
            if stage in reruns:
                assert unchanged == 0 and rerun > 0, (what, stage, got)
            elif f"{stage}:1" in reruns:
                assert rerun == 1, (what, stage, got)
            else:
                assert rerun == 0, (what, stage, got)
        assert got["specs"] == "written", what  # every change here reaches the specs
        fresh = tmp_path / f"fresh_{what.replace(' ', '_')}"
        _plan(site, manifest, fresh)
        assert _files(out) == _files(fresh), what  # incremental == from scratch, byte for byte
