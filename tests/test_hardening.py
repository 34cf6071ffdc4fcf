"""Hostile and careless input, case by case: a one-line error naming the file or key, a non-zero
exit, and nothing outside the release folder changed (issue "Hardening")."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, copy_release, rehash, write_manifest

from parcel3d.core.errors import ConfigError
from parcel3d.core.config.manifest import load_recipe


def farm(*args, timeout=600, **kw):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, **kw)


def one_error_line(proc) -> str:
    """The single 'error: ...' line a failing command prints (and nothing like a traceback)."""
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text, text[-2000:]
    lines = [l for l in proc.stderr.splitlines() if l.startswith("error:") or ": error:" in l]
    assert len(lines) == 1, proc.stderr[-2000:]
    return lines[0]


def snapshot(folder: Path) -> dict:
    """Everything under ``folder``: (relative path -> (size, mtime)) to prove nothing changed."""
    return {p.relative_to(folder).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file() or p.is_dir()}


# --------------------------------------------------------------------------------------------
# manifest and --set values: one validation pass, before any stage runs

SET_CASES = [
    ("seed=-1", "--set seed", "'seed' must be within [0, 4294967295], got -1"),
    ("scenes.per_group=-1", "--set scenes.per_group", "'scenes.per_group' must be within [1, 1000000], got -1"),
    ("decals.logos=[3,0]", "--set decals.logos", "'decals.logos' must have low <= high, got [3, 0]"),
    ("decals.logos=[3,1]", "--set decals.logos", "'decals.logos' must have low <= high, got [3, 1]"),
    ("render.adaptive_threshold=NaN", "--set render.adaptive_threshold", "not a valid JSON value"),
    ("decals.shipping_p=7", "--set decals.shipping_p", "'decals.shipping_p' must be within [0, 1], got 7"),
    ("textures.cardboard_p=-2", "--set textures.cardboard_p", "'textures.cardboard_p' must be within [0, 1]"),
    ("render.samples=1000000000", "--set render.samples", "'render.samples' must be within [1, 65536]"),
    ("render.width=1e22", "--set render.width", "'render.width' must be an integer, got 1e+22"),
    ("render.width=[1,", "--set render.width", "not a valid JSON value"),
    ("render.widht=5", "--set render.widht", "unknown key 'render.widht'"),
    ("damage.preset=user:../../outside", "--set damage.preset", "must be letters, digits"),
    ("scenes.preset=../../etc/passwd", "--set scenes.preset", "must be letters, digits"),
    ("render.device=tpu", "--set render.device", "must be one of cpu, gpu, auto"),
]


@pytest.mark.parametrize("item, source, message", SET_CASES)
def test_bad_set_values_are_one_line_errors_naming_the_key(item, source, message, tmp_path):
    with pytest.raises(ConfigError) as err:
        load_recipe(REPO / "recipes" / "demo.json", [item])
    assert str(err.value).startswith(f"{source}: ") and message in str(err.value), str(err.value)
    assert "demo.json" not in str(err.value)  # blamed on --set, not on the file


def test_bad_set_value_stops_plan_before_any_stage(tmp_path):
    out = tmp_path / "rel"
    proc = farm("plan", "--out", out, "--set", "scenes.per_group=-1")
    assert proc.returncode == 1
    assert one_error_line(proc) == "error: --set scenes.per_group: 'scenes.per_group' must be within [1, 1000000], " \
                                   "got -1"
    assert not out.exists()  # no stage ran, nothing was written


@pytest.mark.parametrize("content, message", [
    (b'{"seed": 1, "seed": 2}', "has the key 'seed' twice"),
    (b'{"seed": 1, "name": "\xff\xfe"}', "is not UTF-8 text (byte 0xff at offset"),
    (b'{"render": {"width": NaN}}', "not valid JSON"),
    (b'{"render": {"width": 64}, "decals": {"fragile_p": 1.5}}', "'decals.fragile_p' must be within [0, 1]"),
    (b'[1, 2]', "a manifest must be a JSON object"),
])
def test_bad_manifest_files_name_the_file(content, message, tmp_path):
    path = tmp_path / "manifest.json"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        load_recipe(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)


def test_cli_numbers_are_checked_by_argparse(tmp_path):
    for args, flag in ((["render", "--out", tmp_path, "--retries", "-1"], "--retries"),
                       (["textures", "--out", tmp_path, "--size", "0"], "--size"),
                       (["textures", "--out", tmp_path, "--size", "-5"], "--size"),
                       (["damage", "--catalog", tmp_path / "c.json", "--count", "-3", "--out", tmp_path], "--count"),
                       (["render", "--out", tmp_path, "--workers", "0"], "--workers"),
                       (["plan", "--out", tmp_path, "--num-shards", "0"], "--num-shards")):
        proc = farm(*args)
        assert proc.returncode == 2 and f"argument {flag}" in proc.stderr and "Traceback" not in proc.stderr, args
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------------------------
# asset roots and inputs


def test_plan_on_a_missing_gso_root_fails_before_baking_anything(tmp_path):
    out = tmp_path / "rel"
    proc = farm("plan", "--out", out, "--set", f'assets.gso=["{tmp_path / "nope"}"]')
    assert proc.returncode == 1
    assert one_error_line(proc) == f"error: {tmp_path / 'nope'}: GSO root (assets.gso) is not a folder or a zip"
    assert not (out / "assets").exists()  # no boards baked for nothing


def test_plan_with_no_gso_roots_fails_before_baking_anything(tmp_path):
    manifest = write_manifest(tmp_path / "m.json", {"seed": 1})
    proc = farm("plan", "--manifest", manifest, "--out", tmp_path / "rel")
    assert proc.returncode == 1 and "assets.gso: no GSO roots" in one_error_line(proc)
    assert not (tmp_path / "rel" / "assets").exists()


def test_damage_without_variants_is_an_error(sample_catalog, tmp_path):
    catalog = tmp_path / "catalog.json"
    catalog.write_bytes(sample_catalog[0].read_bytes())
    proc = farm("damage", "--catalog", catalog, "--count", "2", "--out", tmp_path / "d")
    assert proc.returncode == 1 and f"{tmp_path / 'assets/scaled'}: no scaled variants" in one_error_line(proc)


def test_fifo_device_link_and_undecodable_texture_in_the_catalog(sample_pack, tmp_path):
    import shutil

    root = tmp_path / "gso"
    for name in ("Dr_Gruen_Mint_Tea", "Polar_Fizz_Cola_12_Pack", "Brightwave_Router_AX3000"):
        shutil.copytree(sample_pack / name, root / name)
    fifo = root / "Dr_Gruen_Mint_Tea" / "meshes" / "model.obj"
    fifo.unlink()
    os.mkfifo(fifo)  # a reader that opens it would block forever
    zero = root / "Polar_Fizz_Cola_12_Pack" / "meshes" / "model.obj"
    zero.unlink()
    zero.symlink_to("/dev/zero")  # a reader would grow memory without bound (and it is outside the model)
    texture = root / "Brightwave_Router_AX3000" / "materials" / "textures" / "texture.png"
    texture.write_text("not a png at all")
    proc = farm("catalog", "--gso", root, "--out", tmp_path / "catalog.json", "--workers", "1", timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "catalog.json").read_text())
    errors = {s["source"]: s["error"] for s in doc["skipped"]}
    assert "is a FIFO, not a regular file" in errors["gso:Dr_Gruen_Mint_Tea"]
    assert errors["gso:Polar_Fizz_Cola_12_Pack"].endswith("meshes/model.obj: links outside its model folder")  # never opened
    router = next(m for m in doc["models"] if m["name"] == "Brightwave_Router_AX3000")
    assert "texture" not in router["files"]  # untextured, never a magenta render
    assert any("materials/textures/texture.png: texture does not decode" in w for w in router["warnings"])


def test_links_out_of_a_model_or_its_root_skip_that_model_only(sample_pack, tmp_path):
    """Found by our adversarial run: one link out of a root used to stop the whole catalog after
    reading the outside file."""
    import shutil

    root, outside = tmp_path / "gso", tmp_path / "outside"
    for name in ("Dr_Gruen_Mint_Tea", "Polar_Fizz_Cola_12_Pack", "Brightwave_Router_AX3000"):
        shutil.copytree(sample_pack / name, root / name)
    shutil.copytree(sample_pack / "Kornblume_Muesli_750g", outside / "Kornblume_Muesli_750g")
    mesh = root / "Dr_Gruen_Mint_Tea" / "meshes" / "model.obj"
    mesh.unlink()
    mesh.symlink_to(outside / "Kornblume_Muesli_750g" / "meshes" / "model.obj")
    meta = root / "Polar_Fizz_Cola_12_Pack" / "metadata.pbtxt"
    meta.unlink()
    meta.symlink_to(outside / "Kornblume_Muesli_750g" / "metadata.pbtxt")
    (root / "Linked_In").symlink_to(outside / "Kornblume_Muesli_750g")  # a whole model folder from elsewhere
    proc = farm("catalog", "--gso", root, "--out", tmp_path / "cat" / "catalog.json", "--workers", "1", timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "cat" / "catalog.json").read_text())
    assert [m["name"] for m in doc["models"]] == ["Brightwave_Router_AX3000"]
    errors = {s["source"]: s["error"] for s in doc["skipped"]}
    assert errors["gso:Dr_Gruen_Mint_Tea"].endswith("meshes/model.obj: links outside its model folder")
    assert errors["gso:Polar_Fizz_Cola_12_Pack"].endswith("metadata.pbtxt: links outside its model folder")
    assert errors["gso:Linked_In"] == "gso:Linked_In: links outside every GSO root"
    assert str(outside) not in (tmp_path / "cat" / "catalog.json").read_text()  # no machine path stored
    assert all("\n" not in e for e in errors.values())


def test_scene_preset_with_min_above_max_is_one_line(tmp_path):
    from parcel3d.core.config.presets import load_preset

    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "p4.json").write_text(json.dumps({"distractors": {"min": 5, "max": 1}}))
    os.environ["PARCEL3D_USER_PRESETS"] = str(tmp_path)
    try:
        with pytest.raises(ConfigError, match=r"p4\.json: 'distractors\.min' \(5\) is above 'distractors\.max' \(1\)"):
            load_preset("scenes", "user:p4")
    finally:
        del os.environ["PARCEL3D_USER_PRESETS"]


def test_hostile_mtl_cannot_pull_files_from_outside_the_model(sample_pack, tmp_path):
    import shutil

    from parcel3d.core.catalog.gso import load_model

    model = tmp_path / "gso" / "Dr_Gruen_Mint_Tea"
    shutil.copytree(sample_pack / "Dr_Gruen_Mint_Tea", model)
    secret = tmp_path / "secret.png"
    shutil.copyfile(model / "materials/textures/texture.png", secret)
    (model / "materials/textures/texture.png").unlink()
    (model / "meshes/model.mtl").write_text("newmtl m\nmap_Kd ../../../secret.png\n")
    assert load_model(model).texture is None


def test_broken_env_maps_fail_the_plan_naming_the_file(tmp_path):
    from farm.stages.imports import import_envmaps

    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "text.exr").write_text("this is not an EXR")
    (maps / "notes.hdr").write_text("# just a note\n")
    # a real header, then 3 of 8 scanlines: only a full decode finds it
    flat = bytes([128, 128, 128, 129]) * 16
    (maps / "cut.hdr").write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 8 +X 16\n" + flat * 3)
    (maps / "square.hdr").write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 8 +X 8\n" + flat[:32] * 8)
    items, failed = import_envmaps([str(maps)], tmp_path / "out")
    assert items == [] and len(failed) == 4 and all("\n" not in f for f in failed)
    assert any(f.startswith(f"{maps / 'text.exr'}: cannot read EXR") for f in failed), failed
    assert any(f.startswith(f"{maps / 'notes.hdr'}: not a Radiance HDR file") for f in failed), failed
    assert any(f.startswith(f"{maps / 'cut.hdr'}: ") and "truncated" in f for f in failed), failed
    assert any(f.startswith(f"{maps / 'square.hdr'}: 8x8 is not an equirectangular") for f in failed), failed
    assert not list((tmp_path / "out").glob("*.hdr"))  # nothing broken was linked in


# --------------------------------------------------------------------------------------------
# specs: confinement, truth over trust


@pytest.fixture
def rel(planned, tmp_path):
    return copy_release(planned, tmp_path / "rel")


def _lines(specs):
    return "".join(json.dumps(s) + "\n" for s in specs)


@pytest.mark.parametrize("field, value, message", [
    ("scene_id", "../../../victim", "scene_id '../../../victim' must be"),
    ("split", "../../../x", "split '../../../x' is not one of train, validation, test"),
])
def test_spec_ids_cannot_leave_the_release(field, value, message, rel, specs, tmp_path):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("keep me")
    before = snapshot(tmp_path)
    bad = {**specs[0], field: value}
    (tmp_path / "bad.jsonl").write_text(_lines([rehash(bad)]))
    proc = farm("render", "--out", rel, "--specs", tmp_path / "bad.jsonl", "--workers", "1")
    assert proc.returncode == 1 and message in proc.stdout, proc.stdout
    after = snapshot(tmp_path)
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    assert all(k.startswith("rel/logs") or k in ("rel", "bad.jsonl") for k in changed), changed
    assert (victim / "precious.txt").read_text() == "keep me"
    assert message in (rel / "logs" / "render-failures.log").read_text()  # the record of the failure is kept


def test_spec_asset_ids_resolve_only_inside_the_release(rel, specs, tmp_path):
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.assets.spec_files import resolve

    spec = json.loads(json.dumps(specs[0]))
    spec["assets"]["board:/etc/passwd"] = "0" * 64
    spec["texture"] = {**spec["texture"], "kind": "cardboard", "compose": True, "cardboard": {"asset": "board:/etc/passwd",
                                                                                             "tile_m": 0.5}}
    spec = rehash(spec)
    with pytest.raises(ConfigError, match="unknown asset 'board:/etc/passwd'"):
        resolve(spec, Registry.load(rel))
    doc = json.loads((rel / "assets/registry.json").read_text())
    board = next(k for k in doc["assets"] if k.startswith("board:"))
    doc["assets"][board]["files"]["image"] = "../../../../etc/hostname"
    (rel / "assets/registry.json").unlink()
    (rel / "assets/registry.json").write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="must be a relative path inside its root"):
        Registry.load(rel).path(board, "image")


def test_edited_spec_keeping_its_old_hash_is_refused(rel, specs, tmp_path):
    edited = json.loads(json.dumps(specs[1]))
    edited["camera"]["focal_mm"] = 50.0  # the old hash stays
    (tmp_path / "edited.jsonl").write_text(_lines([edited]))
    proc = farm("render", "--out", rel, "--specs", tmp_path / "edited.jsonl", "--workers", "1")
    assert proc.returncode == 1 and "spec hash does not match its content" in proc.stdout


@pytest.mark.blender
def test_duplicate_ids_and_a_non_utf8_line_fail_alone(rel, specs, tmp_path):
    pytest.importorskip("bpy")
    path = rel / "specs" / "scenes.jsonl"
    path.unlink()
    tiny = [rehash({**s, "render": {**s["render"], "width": 32, "height": 24, "samples": 1}}) for s in specs[:2]]
    path.write_bytes(_lines([tiny[0]]).encode() + b'{"version": 2, "x": "\xff"}\n' + _lines([tiny[1], tiny[0]]).encode())
    proc = farm("render", "--out", rel, "--workers", "1")
    assert proc.returncode == 1
    assert "2 rendered, 0 already done, 2 failed" in proc.stdout, proc.stdout
    assert f"{path}:2: spec line is not UTF-8 text" in proc.stdout
    assert f"{path}:4: duplicate scene_id {tiny[0]['scene_id']!r} (first at {path}:1)" in proc.stdout
    merged = farm("merge", "--out", rel)
    assert merged.returncode == 1 and f"scene_id {tiny[0]['scene_id']!r} appears more than once" in merged.stderr


# --------------------------------------------------------------------------------------------
# disks, folders, locks


def test_plan_into_an_uncreatable_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = farm("plan", "--out", blocker / "rel", "--set", f'assets.gso=["{tmp_path}"]')
    assert proc.returncode == 1
    assert one_error_line(proc).startswith(f"error: {blocker / 'rel'}: cannot create the release folder")


def test_a_second_render_of_a_shard_says_who_holds_it_and_stale_locks_are_taken_over(rel, tmp_path):
    from farm.locks import exclusive, lock_path

    with exclusive(rel, "render-shard-00000-of-00001", "render"):
        proc = farm("render", "--out", rel, "--workers", "1")
        assert proc.returncode == 1
        line = one_error_line(proc)
        assert f"{lock_path(rel, 'render-shard-00000-of-00001')}: render of shard 0/1" in line
        assert f"is already running (pid {os.getpid()} on" in line
        m = write_manifest(tmp_path / "m.json", {"assets": {"gso": [str(rel / "nowhere")]}})
        replan = farm("plan", "--manifest", m, "--out", rel)  # would rewrite what the render reads
        assert replan.returncode == 1
        assert one_error_line(replan).startswith(f"error: {rel}: 1 render(s) running here (render-shard-00000-of-00001"
                                                 f": pid {os.getpid()} on ")
    stale = lock_path(rel, "plan")
    stale.write_text(json.dumps({"host": __import__("parcel3d.core.io.procs").core.io.procs.host(), "pid": 2**22 + 12345,
                                 "since": 0}))
    with exclusive(rel, "plan", "plan") as path:  # its owner is dead: taken over
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert not stale.exists()


def _small_file_limit():
    import resource

    resource.setrlimit(resource.RLIMIT_FSIZE, (4_000, 4_000))  # a disk that fills after 4 kB per file


def test_plan_and_release_on_a_full_disk_are_one_line_errors_and_leave_no_half_release(sample_pack, tmp_path):
    out = tmp_path / "rel"
    proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--out", str(out), "--workers", "1",
                           "--set", f'assets.gso=["{sample_pack}"]'], cwd=REPO, capture_output=True, text=True,
                          timeout=300, preexec_fn=_small_file_limit)
    assert proc.returncode == 1 and "cannot write: File too large" in one_error_line(proc)
    assert not (out / "catalog.json").exists() and not list(out.rglob(".*.tmp-*"))


@pytest.mark.blender
def test_release_on_a_full_disk_writes_no_half_release(release, tmp_path):
    pytest.importorskip("bpy")
    out = copy_release(release[0], tmp_path / "rel")
    import shutil

    shutil.copytree(release[0] / "scenes", out / "scenes")
    proc = subprocess.run([sys.executable, "-m", "farm", "release", "--out", str(out)], cwd=REPO, capture_output=True,
                          text=True, timeout=300, preexec_fn=_small_file_limit)
    assert proc.returncode == 1 and "cannot write" in (proc.stdout + proc.stderr)
    for name in ("DATASHEET.md", "SHA256SUMS", "preview.jpg", "Parcel3D_train.json"):
        assert not (out / name).exists(), name  # all or nothing
    assert not (out / "stats").exists() and not list(out.glob(".release-*"))


# --------------------------------------------------------------------------------------------
# found by our own adversarial run (beyond the list)


@pytest.mark.parametrize("path, value, message", [
    (("effects", "noise_sigma"), 1e300, "effects.noise_sigma must be within [0, 1], got 1e+300"),
    (("render", "seed"), 2**70, "render.seed must be within [0, 2147483647]"),
    (("target", "box", "dimensions"), [1e300, 0.1, 0.1], "target.box.dimensions[0] must be within [0.0001, 1000.0]"),
])
def test_spec_values_beyond_sane_limits_are_refused(specs, path, value, message):
    from parcel3d.core.scenes.spec import validate_spec

    spec = json.loads(json.dumps(specs[0]))
    node = spec
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=re.escape(message)):
        validate_spec(rehash(spec), "scenes.jsonl:1")


def test_an_edited_spec_cannot_take_an_asset_of_another_split(rel, specs):
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.assets.spec_files import resolve

    registry = Registry.load(rel)
    spec = next(s for s in specs if s["split"] != "train" and s["decals"])
    train_label = next(i for i in registry.ids("label") if registry.get(i)["split"] == "train")
    edited = json.loads(json.dumps(spec))
    edited["decals"][0]["artwork"] = train_label
    edited["assets"][train_label] = registry.get(train_label)["sha256"]
    with pytest.raises(ConfigError, match=f"asset '{re.escape(train_label)}' belongs to the train split, not to this "
                                          f"{spec['split']} scene"):
        resolve(rehash(edited), registry)


def test_a_deleted_output_makes_the_scene_unfinished(release, tmp_path):
    import shutil

    from farm.render.worker import is_complete

    src, chosen = release
    copy = tmp_path / "copy"
    shutil.copytree(src, copy)
    assert all(is_complete(copy, s) for s in chosen)
    (copy / "scenes" / chosen[0]["split"] / chosen[0]["scene_id"] / "rgb.png").unlink()
    assert not is_complete(copy, chosen[0]) and is_complete(copy, chosen[1])


def test_stale_staging_of_a_killed_run_is_cleared_and_a_live_one_kept(tmp_path):
    from parcel3d.core.io.atomic import clear_stale_temps, temp_suffix
    from parcel3d.core.io.procs import host

    dead = tmp_path / f".release-{host()}-{2**22 + 4321}"
    live = tmp_path / f".release-{temp_suffix()}"
    other = tmp_path / ".release-elsewhere-12"
    for d in (dead, live, other):
        d.mkdir()
    assert clear_stale_temps(tmp_path, ".release-") == 1
    assert not dead.exists() and live.is_dir() and other.is_dir()


def test_a_scheduler_index_that_is_not_a_number_is_an_error(rel):
    proc = farm("render", "--out", rel, env={**os.environ, "SLURM_ARRAY_TASK_ID": "abc"})
    assert proc.returncode == 1
    assert one_error_line(proc) == "error: SLURM_ARRAY_TASK_ID: is 'abc', not a shard index (pass --shard to override)"


def test_a_release_inside_its_gso_root_does_not_catalogue_itself(sample_pack, tmp_path):
    import shutil

    root = tmp_path / "gso"
    shutil.copytree(sample_pack / "Dr_Gruen_Mint_Tea", root / "Dr_Gruen_Mint_Tea")
    out = root / "release"
    for d in ("assets/scaled/x", "logs", "extracted/y"):
        (out / d).mkdir(parents=True)
    proc = farm("catalog", "--gso", root, "--out", out / "catalog.json", "--workers", "1", timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "catalog.json").read_text())
    assert [m["name"] for m in doc["models"]] == ["Dr_Gruen_Mint_Tea"] and doc["skipped"] == []


@pytest.mark.blender
def test_a_damaged_output_is_done_for_resume_and_rendered_again_with_verify(release, tmp_path):
    """``render`` trusts a finished scene's files (resuming 13k scenes re-hashes nothing); ``render --verify``
    re-hashes them against the marker, so what ``validate`` flagged is rendered again, to the same bytes."""
    import shutil

    from farm.render.worker import is_complete

    src, chosen = release
    copy = tmp_path / "copy"
    shutil.copytree(src, copy)
    scene = copy / "scenes" / chosen[0]["split"] / chosen[0]["scene_id"]
    good = (scene / "depth.exr").read_bytes()
    (scene / "depth.exr").write_bytes(good[: len(good) // 2])  # truncated after the render
    assert is_complete(copy, chosen[0]) and not is_complete(copy, chosen[0], verify=True)
    assert is_complete(copy, chosen[1], verify=True)
    plain = farm("render", "--out", copy, "--workers", "1")
    assert plain.returncode == 0 and f"0 rendered, {len(chosen)} already done" in plain.stdout
    verified = farm("render", "--out", copy, "--workers", "1", "--verify")
    assert verified.returncode == 0, verified.stdout + verified.stderr
    assert f"1 rendered, {len(chosen) - 1} already done, 0 failed" in verified.stdout
    assert (scene / "depth.exr").read_bytes() == good
