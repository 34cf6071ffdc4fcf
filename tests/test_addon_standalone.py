"""Installed from its zip alone, the extension plans, renders a shard and bakes boards from the Farm panel.

The session runs the way Blender's own Python does: without this venv's site-packages (``python -S``),
with only the bpy module and what Blender bundles (numpy, requests, ...) on the path. Everything
else -- the farm's orchestration and trimesh, scipy, manifold3d, OpenEXR, Pillow, rtree, tqdm --
must come from the zip. The wheels are this venv's installed packages packed back into wheels
(no network), so the build is the real one for linux-x64 / this Python.
"""

import base64
import csv
import hashlib
import io
import json
import re
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from conftest import REPO

from farm.tools.addon import WHEEL_PACKAGES

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _wheel_from_installed(name: str, folder: Path) -> Path:
    """Pack an installed distribution back into a wheel (its RECORD's files, its WHEEL tags)."""
    dist = metadata.distribution(name)
    tags = [line.split(":", 1)[1].strip() for line in dist.read_text("WHEEL").splitlines() if line.startswith("Tag:")]
    py, abi, plat = (".".join(sorted({t.split("-")[i] for t in tags})) for i in range(3))
    stem = f"{re.sub(r'[-_.]+', '_', dist.metadata['Name'])}-{dist.version}"
    path = folder / f"{stem}-{py}-{abi}-{plat}.whl"
    rows = []
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for f in dist.files:
            rel = str(f)
            if rel.startswith("..") or "__pycache__" in rel or rel.endswith((".pyc", "RECORD", "INSTALLER",
                                                                                "REQUESTED", "direct_url.json")):
                continue
            data = Path(dist.locate_file(f)).read_bytes()
            z.writestr(rel, data)
            rows.append([rel, "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode(),
                         str(len(data))])
        record = f"{stem}.dist-info/RECORD"
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(rows + [[record, "", ""]])
        z.writestr(record, buf.getvalue())
    return path


def _blender_like_site(dest: Path) -> Path:
    """bpy and its own requirements (what a Blender binary bundles), linked into one folder."""
    from farm.tools.compat_session import build_site

    seen = build_site(dest)
    assert not {_norm(p) for p in WHEEL_PACKAGES} & set(seen), "bpy itself brings a package the zip must ship"
    return dest


SESSION = r'''
import importlib.util, json, sys, time
from pathlib import Path
import bpy
zip_path, manifest, out, cancel_out = sys.argv[1:5]
report = {"farm_on_path": importlib.util.find_spec("farm") is not None,
          "trimesh_from": str(Path(importlib.util.find_spec("trimesh").origin).parents[1])
                          if importlib.util.find_spec("trimesh") else None}
bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
module = "bl_ext.user_default.parcel3d"
report["trimesh_after_install"] = str(Path(importlib.util.find_spec("trimesh").origin).parents[1])
prefs = bpy.context.preferences.addons[module].preferences
prefs.output_folder = out
settings = bpy.context.scene.parcel3d
settings.manifest_path, settings.num_shards, settings.shard = manifest, 6, 0
settings.bake_count, settings.bake_size = 2, 16
from bl_ext.user_default.parcel3d.ui import jobs, ops_farm
run = ops_farm.runner(bpy.context)
report["runner"] = [run.kind, str(run.root)]
report["poll"] = bpy.ops.parcel3d.farm_job.poll()
for kind in ("plan", "render", "textures"):
    try:
        report[kind] = sorted(bpy.ops.parcel3d.farm_job(kind=kind))
    except RuntimeError as exc:
        report[kind] = str(exc)
report["plan_log"] = (Path(out) / "logs" / "gui-plan.log").read_text().splitlines()[:1]
# cancel: a bigger bake, stopped once the progress bar moved; finished boards stay, a rerun resumes
argv = run.argv("textures", "--out", cancel_out, "--count", "30", "--size", "192", "--workers", "1")
from bl_ext.user_default.parcel3d.ui.preferences import data_folder
env = {**dict(run.env), "BLENDER_USER_EXTENSIONS": str(data_folder("farm", "blender-extensions"))}
job = jobs.Job("textures", argv, Path(cancel_out) / "job.log", env=env)
job.start(Path(cancel_out).parent)
deadline = time.time() + 600
while time.time() < deadline:
    done, fraction = job.poll()
    if done or 0 < fraction < 1:  # mid-bake: the bar moved and boards remain
        break
    time.sleep(0.2)
report["progress_seen"] = fraction
job.cancel()
report["cancel_code"] = job.returncode
report["cancel_last"] = job.last_line()
report["kept"] = sorted(p.name for p in Path(cancel_out).glob("board_*.json"))
rerun = jobs.Job("textures", argv, Path(cancel_out) / "rerun.log", env=env)
rerun.start(Path(cancel_out).parent)
rerun.process.wait()
rerun.poll()
report["rerun"] = [rerun.returncode, rerun.last_line()]
# the jobs' Blender sessions reset to factory settings many times: this session's wheels are still installed
site = Path(importlib.util.find_spec("PIL").origin).parent
report["wheels_intact"] = (site / "PngImagePlugin.py").is_file()
print("REPORT " + json.dumps(report))
'''


def test_zip_alone_plans_renders_and_bakes_from_the_farm_panel(sample_pack, tmp_path):
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    for name in WHEEL_PACKAGES:
        _wheel_from_installed(name, wheels)
    py = f"{sys.version_info.major}.{sys.version_info.minor}"
    build = subprocess.run([sys.executable, "-m", "farm", "addon", "--out", str(tmp_path / "addon"), "--wheels",
                            str(wheels), "--platform", "linux-x64", "--python", py], cwd=REPO, capture_output=True,
                           text=True, timeout=900)
    assert build.returncode == 0, build.stdout + build.stderr
    (zip_path,) = (tmp_path / "addon").glob("parcel3d-*-linux_x64.zip")
    site = _blender_like_site(tmp_path / "blender-python" / "site-packages")
    manifest = tmp_path / "tiny.json"
    manifest.write_text(json.dumps({
        "seed": 23, "assets": {"gso": [str(sample_pack)], "shared_across_splits": ["boards"]},  # two boards
        "variants": {"per_model": 1},
        "scenes": {"per_group": 1, "damaged_fraction": 0.0},
        "textures": {"count": 2, "size": 16, "composite_size": 64},
        "decals": {"logos": [0, 0], "shipping_p": 0.0, "fragile": [0, 0], "fragile_p": 0.0},
        "render": {"width": 64, "height": 48, "samples": 1}}))
    home, out, cancel_out = tmp_path / "home", tmp_path / "release", tmp_path / "cancel" / "boards"
    script = tmp_path / "session.py"
    script.write_text(SESSION)
    env = {"BLENDER_USER_RESOURCES": str(home), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
           "PYTHONPATH": str(site), "PARCEL3D_NO_PROGRESS": "1"}
    proc = subprocess.run([sys.executable, "-S", str(script), str(zip_path), str(manifest), str(out), str(cancel_out)],
                          capture_output=True, text=True, timeout=1500, env=env, cwd=tmp_path)
    line = next((l for l in proc.stdout.splitlines() if l.startswith("REPORT ")), None)
    assert line, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads(line[len("REPORT "):])
    installed = home / "extensions" / "user_default" / "parcel3d"
    # before the install nothing of the project or its packages is importable; after it, only from the extension
    assert report["farm_on_path"] is False and report["trimesh_from"] is None
    assert report["trimesh_after_install"].startswith(str(home / "extensions"))
    assert report["runner"] == ["bundled", str(installed)] and report["poll"] is True
    assert report["plan"] == report["render"] == report["textures"] == ["FINISHED"], report
    assert report["wheels_intact"] is True
    assert report["plan_log"] == [f"parcel3d farm from {installed} ({sys.executable})"]
    specs = (out / "specs" / "scenes.jsonl").read_text().splitlines()
    assert len(specs) == 6  # one scene per group of the sample pack
    rendered = sorted(out.glob("scenes/*/*/_complete.json"))
    assert len(rendered) == 1  # shard 0 of 6: scene line 1
    record = json.loads((rendered[0].parent / "annotations.json").read_text())
    assert record["spec"] == json.loads(specs[0]) and record["annotations"][0]["render_device"] == {"kind": "cpu"}
    index = json.loads((out / "assets" / "textures" / "textures.json").read_text())
    assert [i["file"] for i in index["items"]] == ["board_0000.png", "board_0001.png"]
    # cancel stops the job (SIGINT: KeyboardInterrupt, exit 130) after progress showed; the rerun resumes
    assert 0 < report["progress_seen"] < 1 and report["cancel_code"] == 130, report
    assert 0 < len(report["kept"]) < 30
    assert report["rerun"][0] == 0 and f"{len(report['kept'])} unchanged" in report["rerun"][1], report
