"""The built extension zip installs into a fresh Blender session, works, and unregisters cleanly."""

import base64
import hashlib
import json
import subprocess
import sys
import zipfile

import pytest
from conftest import REPO

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

SESSION = r'''
import json, sys
from pathlib import Path
import bpy
zip_path, model, spec_file, home = sys.argv[1:5]
report = {}
report["install"] = sorted(bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                                     enable_on_install=True))
module = "bl_ext.user_default.parcel3d"
report["enabled"] = module in bpy.context.preferences.addons
import parcel3d_probe_wheel
report["wheel"] = parcel3d_probe_wheel.VALUE
report["panels"] = sorted(n for n in dir(bpy.types) if n.startswith("PARCEL3D_PT"))
ops = {}
ops["assets"] = bpy.ops.parcel3d.import_gso(directory=model)
ops["damage"] = bpy.ops.parcel3d.save_damage_preset(name="from_install_test")
ops["material"] = bpy.ops.parcel3d.apply_cardboard()
bpy.context.scene.parcel3d.spec_path = spec_file
ops["scene"] = bpy.ops.parcel3d.load_scene_spec()
ops["farm"] = bpy.ops.parcel3d.open_release_folder()
report["ops"] = {k: sorted(v) for k, v in ops.items()}
report["user_files"] = sorted(str(p.relative_to(home)) for p in Path(home).rglob("*.json"))
bpy.ops.preferences.addon_disable(module=module)
report["left_types"] = sorted(n for n in dir(bpy.types) if n.startswith("PARCEL3D"))
report["left_scene_prop"] = hasattr(bpy.types.Scene, "parcel3d")
report["left_ops"] = [n for n in dir(bpy.ops.parcel3d) if not n.startswith("_")]
installed = Path(home) / "extensions" / "user_default" / "parcel3d"
report["installed_files"] = sorted(str(p.relative_to(installed)) for p in installed.rglob("*")
                                   if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc")
repo = [r.module for r in bpy.context.preferences.extensions.repos].index("user_default")
report["uninstall"] = sorted(bpy.ops.extensions.package_uninstall(repo_index=repo, pkg_id="parcel3d"))
report["after_uninstall"] = sorted(str(p.relative_to(home)) for p in Path(home).rglob("*.json"))
print("REPORT " + json.dumps(report))
'''


def _tiny_wheel(folder):
    """A real (tiny) wheel, so the manifest's ``wheels`` path is exercised without a download."""
    name = "parcel3d_probe_wheel-1.0-py3-none-any.whl"
    files = {"parcel3d_probe_wheel/__init__.py": b"VALUE = 42\n",
             "parcel3d_probe_wheel-1.0.dist-info/METADATA": b"Metadata-Version: 2.1\nName: parcel3d-probe-wheel\n"
                                                            b"Version: 1.0\n",
             "parcel3d_probe_wheel-1.0.dist-info/WHEEL": b"Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\n"
                                                         b"Tag: py3-none-any\n"}
    record = []
    for path, data in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(data)}")
    record.append("parcel3d_probe_wheel-1.0.dist-info/RECORD,,")
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(folder / name, "w") as z:
        for path, data in files.items():
            z.writestr(path, data)
        z.writestr("parcel3d_probe_wheel-1.0.dist-info/RECORD", "\n".join(record) + "\n")
    return folder


def test_extension_zip_installs_runs_one_operator_per_panel_and_unregisters(planned, sample_pack, tmp_path):
    build = subprocess.run([sys.executable, "-m", "farm", "addon", "--out", str(tmp_path / "addon"), "--wheels",
                            str(_tiny_wheel(tmp_path / "wheels"))], cwd=REPO, capture_output=True, text=True,
                           timeout=300)
    assert build.returncode == 0, build.stderr
    zip_path = tmp_path / "addon" / "parcel3d-0.1.0.zip"
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()
        manifest = z.read("blender_manifest.toml").decode()
    assert "blender_manifest.toml" in names and "__init__.py" in names and not any("__pycache__" in n for n in names)
    assert 'wheels = [\n  "./wheels/parcel3d_probe_wheel-1.0-py3-none-any.whl"' in manifest
    assert "wheels/parcel3d_probe_wheel-1.0-py3-none-any.whl" in names
    spec_file = planned / "specs" / "scenes.jsonl"  # a release's plan: its line 1 loads from its assets
    home = tmp_path / "home"
    script = tmp_path / "session.py"
    script.write_text(SESSION)
    env = {"BLENDER_USER_RESOURCES": str(home), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    proc = subprocess.run([sys.executable, str(script), str(zip_path), str(sample_pack / "Polar_Fizz_Cola_12_Pack"),
                           str(spec_file), str(home)], capture_output=True, text=True, timeout=600, env=env,
                          cwd=tmp_path)
    line = next((l for l in proc.stdout.splitlines() if l.startswith("REPORT ")), None)
    assert line, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads(line[len("REPORT "):])
    assert report["install"] == ["FINISHED"] and report["enabled"] and report["wheel"] == 42
    assert report["panels"] == ["PARCEL3D_PT_assets", "PARCEL3D_PT_damage", "PARCEL3D_PT_farm",
                                "PARCEL3D_PT_material", "PARCEL3D_PT_scene"]
    assert all(v == ["FINISHED"] for v in report["ops"].values()), report["ops"]
    # user presets land in the artist's data folder (outside the extension), never beside the add-on
    data = tmp_path / "Parcel3D"
    assert (data / "presets" / "damage" / "from_install_test.json").is_file()
    assert (data / "releases" / "gui").is_dir()  # the default release folder, made by Open Release Folder
    # uninstalling removes the extension's code and caches, never the artist's presets or releases
    assert report["uninstall"] == ["FINISHED"] and not (home / "extensions" / "user_default" / "parcel3d").exists()
    assert (data / "presets" / "damage" / "from_install_test.json").is_file() and (data / "releases" / "gui").is_dir()
    written = set(report["installed_files"])
    assert written - set(names) == set(), "files written beside the add-on"
    assert report["left_types"] == [] and report["left_scene_prop"] is False and report["left_ops"] == []
