"""The catalog command end to end: the sample pack's intended classes, bad input, determinism."""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from farm.stages.catalog import run_catalog
from farm.tools.samplepack import expected_classes
from parcel3d.core.io.objio import read_obj

REPO = Path(__file__).resolve().parent.parent


def test_sample_pack_lands_in_intended_classes(sample_catalog):
    _, doc = sample_catalog
    got = {m["name"]: m["class"] for m in doc["models"]}
    assert got == expected_classes()
    picked = [m for m in doc["models"] if m["class"] == "picked"]
    assert len(picked) >= 10 and len({m["group"] for m in picked}) >= 4
    assert sum(c == "distractor" for c in got.values()) >= 8 and sum(c == "removed" for c in got.values()) == 2
    # every group sits in one split; with the demo seed every split has a group
    by_group = {}
    for m in picked:
        by_group.setdefault(m["group"], set()).add(m["split"])
    assert all(len(s) == 1 for s in by_group.values())
    assert {m["split"] for m in picked} == {"train", "validation", "test"}
    assert doc["skipped"] == [] and doc["summary"]["warnings"] == 0


def test_catalog_format_and_checksums(sample_catalog, sample_pack):
    import hashlib

    from parcel3d.core.assets.roots import Roots

    path, doc = sample_catalog
    roots = Roots([sample_pack], path.parent)
    text = path.read_text()
    assert str(sample_pack) not in text and str(path.parent) not in text  # no machine paths stored
    for m in doc["models"]:
        for key in ("name", "class", "chamfer", "normal_consistency", "brand", "category", "group", "split", "files",
                    "key"):
            assert key in m
        for role in ("mesh", "mtl", "texture", "metadata"):
            f = m["files"][role]
            assert f["path"].startswith("gso:") or f["path"].startswith("extracted/")
            assert hashlib.sha256(roots.resolve(f["path"]).read_bytes()).hexdigest() == f["sha256"]
    zipped = [m for m in doc["models"] if m["source"].endswith(".zip")]
    assert len(zipped) == 2 and all(m["files"]["mesh"]["path"].startswith("extracted/") for m in zipped)
    brands = {m["name"]: m["brand"] for m in doc["models"]}
    assert brands["Dr_Gruen_Mint_Tea"] == "Dr. Grün" and brands["Trailrunner_Shoebox_39"] == ""
    groups = {m["name"]: m["group"] for m in doc["models"]}
    assert groups["Trailrunner_Shoebox_42"] == "trailrunner/shoe"  # name-stem fallback


def test_deterministic_and_independent_of_worker_count(sample_pack, demo_recipe, tmp_path):
    a = run_catalog([str(sample_pack)], tmp_path / "a" / "catalog.json", demo_recipe, workers=1)
    b = run_catalog([str(sample_pack)], tmp_path / "b" / "catalog.json", demo_recipe, workers=2)
    assert (tmp_path / "a/catalog.json").read_bytes() == (tmp_path / "b/catalog.json").read_bytes()
    assert a.pop("_stats") == {"scored": 24, "reused": 0, "skipped": 0}
    assert b.pop("_stats")["scored"] == 24 and b == a
    again = run_catalog([str(sample_pack)], tmp_path / "a" / "catalog.json", demo_recipe, workers=2)
    assert again.pop("_stats") == {"scored": 0, "reused": 24, "skipped": 0}  # keyed by content: nothing rescored
    assert json.dumps(again, sort_keys=True) == json.dumps(a, sort_keys=True)
    # the same models under another root path (moved, renamed): same bytes, nothing rescored
    moved = tmp_path / "elsewhere" / "pack"
    shutil.copytree(sample_pack, moved)
    c = run_catalog([str(moved)], tmp_path / "a" / "catalog.json", demo_recipe, workers=2)
    assert c.pop("_stats")["reused"] == 24 and json.dumps(c, sort_keys=True) == json.dumps(a, sort_keys=True)


def _model(root: Path, name: str, obj_text: str, meta: str | None = None):
    d = root / name
    (d / "meshes").mkdir(parents=True)
    (d / "meshes/model.obj").write_text(obj_text)
    (d / "meshes/model.mtl").write_text("newmtl m\nmap_Kd texture.png\n")
    (d / "metadata.pbtxt").write_text(meta if meta is not None else f'name: "{name}"\n')
    return d


CUBE = "\n".join(f"v {x} {y} {z}" for x in (0, 1) for y in (0, 1) for z in (0, 1)) + "\n" + \
    "f 1 2 4 3\nf 5 7 8 6\nf 1 5 6 2\nf 3 4 8 7\nf 1 3 7 5\nf 2 6 8 4\n"


def test_bad_inputs_are_one_line_errors_and_the_batch_goes_on(sample_pack, tmp_path):
    root = tmp_path / "gso"
    root.mkdir()
    shutil.copytree(sample_pack / "Dr_Gruen_Mint_Tea", root / "Dr_Gruen_Mint_Tea")
    good_obj = (sample_pack / "Dr_Gruen_Mint_Tea/meshes/model.obj").read_text()
    _model(root, "Truncated", good_obj[: len(good_obj) * 2 // 3])
    _model(root, "NanMesh", CUBE.replace("v 1 1 1", "v nan 1 1"))
    _model(root, "ZeroArea", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    _model(root, "BadMeta", CUBE, meta='name: "BadMeta\nannotations {')
    _model(root, "NoTexture", CUBE)  # a warning, not an error
    with zipfile.ZipFile(root / "Escape.zip", "w") as zf:
        zf.writestr("meshes/model.obj", CUBE)
        zf.writestr("../../outside.txt", "gotcha")
    unreadable = root / "Unreadable"
    unreadable.mkdir()
    os.chmod(unreadable, 0)
    (root / "Dangling").symlink_to(tmp_path / "does-not-exist")
    out = tmp_path / "release" / "catalog.json"
    try:
        proc = subprocess.run([sys.executable, "-m", "farm", "catalog", "--gso", str(root), "--out", str(out),
                               "--workers", "2"], cwd=REPO, capture_output=True, text=True, timeout=300)
    finally:
        os.chmod(unreadable, 0o755)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert sorted(m["name"] for m in doc["models"]) == ["Dr_Gruen_Mint_Tea", "NoTexture"]
    errors = {s["source"].removeprefix("gso:"): s["error"] for s in doc["skipped"]}
    assert set(errors) == {"Truncated", "NanMesh", "ZeroArea", "BadMeta", "Escape.zip", "Unreadable", "Dangling"}
    expect = {
        "Truncated": ("Truncated/meshes/model.obj", "truncated"),
        "NanMesh": ("NanMesh/meshes/model.obj", "NaN"),
        "ZeroArea": ("ZeroArea/meshes/model.obj", "zero-area"),
        "BadMeta": ("BadMeta/metadata.pbtxt", "unterminated string"),
        "Escape.zip": ("Escape.zip", "escapes the target folder"),
        "Unreadable": ("Unreadable", ""),
        "Dangling": ("Dangling", "cannot read folder"),
    }
    for name, (file_part, problem) in expect.items():
        assert f"gso:{file_part}" in errors[name] and problem in errors[name], errors[name]
        assert "\n" not in errors[name] and str(root) not in errors[name]  # stored without machine paths
        assert f"{root}/{file_part}" in proc.stdout  # the printed summary names the real file
    no_tex = next(m for m in doc["models"] if m["name"] == "NoTexture")
    assert "texture" not in no_tex["files"] and any("texture not found" in w for w in no_tex["warnings"])
    assert not (tmp_path / "outside.txt").exists() and not (root.parent / "outside.txt").exists()
    extracted = out.parent / "extracted"
    assert not extracted.exists() or not any(extracted.iterdir())  # no half-extracted zip
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".")] == []


def test_variants_command_builds_resumes_and_matches_factors(sample_catalog, demo_recipe, tmp_path):
    from farm.stages.variants import run_variants
    from parcel3d.core.catalog.variants import scale_factors

    catalog_path, doc = sample_catalog
    out = tmp_path / "scaled"
    first = run_variants(catalog_path, out, demo_recipe, workers=2)
    assert (first["built"], first["reused"], first["failed"]) == (14, 0, [])
    again = run_variants(catalog_path, out, demo_recipe, workers=2)
    assert (again["built"], again["reused"]) == (0, 14)  # resumed, nothing redone
    entry = next(m for m in doc["models"] if m["name"] == "Polar_Fizz_Cola_12_Pack")
    record = json.loads((out / entry["name"] / "variants.json").read_text())
    assert len(record["variants"]) == 10
    original = read_obj(demo_recipe.assets.gso[0] + "/" + entry["files"]["mesh"]["path"].removeprefix("gso:"))
    for v in record["variants"]:
        factors = scale_factors(demo_recipe.seed, entry["name"], v["index"], demo_recipe.variants)
        assert v["factors"] == pytest.approx(factors, abs=1e-9)
        scaled = read_obj(out / entry["name"] / v["file"])
        # independent check: in the OBB frame, the scaled mesh's extent is the original's times the factors
        to_box = np.linalg.inv(np.asarray(entry["obb"]["transform"]))
        ext0 = np.ptp(original.vertices @ to_box[:3, :3].T, axis=0)
        ext1 = np.ptp(scaled.vertices @ to_box[:3, :3].T, axis=0)
        assert ext1 == pytest.approx(ext0 * factors, rel=1e-4)
        assert scaled.face_uvs is not None and (scaled.face_uvs == original.face_uvs).all()
    mtl = (out / entry["name"] / "model.mtl").read_text()
    assert "map_Kd texture.png" in mtl and (out / entry["name"] / "texture.png").is_file()
    # a damaged output is rebuilt: "the file exists" never counts as done
    (out / entry["name"] / "model_03.obj").write_text("v 0 0 0\n")
    third = run_variants(catalog_path, out, demo_recipe, workers=2)
    assert (third["built"], third["reused"]) == (1, 13)
    assert read_obj(out / entry["name"] / "model_03.obj").vertices.shape == scaled.vertices.shape


def test_cli_help_and_missing_roots(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "farm", "catalog", "--help"], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0 and "--gso" in proc.stdout and "Chamfer" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "farm", "catalog", "--gso", str(tmp_path / "nope"), "--out",
                           str(tmp_path / "c.json")], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 1 and f"{tmp_path / 'nope'}: GSO root (assets.gso) is not a folder or a zip" in proc.stderr


def test_real_gso_sample_catalog(shared_dir, demo_recipe, tmp_path):
    doc = run_catalog([str(shared_dir / "gso_sample")], tmp_path / "catalog.json", demo_recipe, workers=2)
    classes = {m["name"]: m["class"] for m in doc["models"]}
    assert classes == {"Vans_Cereal_Honey_Nut_Crunch_11_oz_box": "picked", "Room_Essentials_Mug_White_Yellow": "distractor"}
    cereal = next(m for m in doc["models"] if m["class"] == "picked")
    assert cereal["group"] == "vans/consumer-goods"
    assert all(any("texture not found" in w for w in m["warnings"]) for m in doc["models"])  # textures absent there
