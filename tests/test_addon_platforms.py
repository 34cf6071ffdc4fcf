"""One extension zip per platform, each with a wheel of every needed package for both Pythons (no network:
tiny generated wheels carrying the real packages' names and platform tags)."""

import base64
import hashlib
import importlib.util
import re
import subprocess
import sys
import tomllib
import zipfile

import pytest
from conftest import REPO

from farm.tools import addon

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed: the build uses its blender_ext")

#: (package, version, python tag, abi tag, platform tag) as on PyPI for the pinned versions.
TAGS = {
    "linux-x64": "manylinux_2_27_x86_64.manylinux_2_28_x86_64",
    "windows-x64": "win_amd64",
    "macos-arm64": "macosx_11_0_arm64",
    "macos-x64": "macosx_10_14_x86_64",
}


#: What artists run: Blender 4.5 / 5.0 (Python 3.11) and 5.1+ (3.13); Intel Macs end with 4.5 LTS.
EXPECTED = {"linux-x64": ("3.11", "3.13"), "windows-x64": ("3.11", "3.13"), "macos-arm64": ("3.11", "3.13"),
            "macos-x64": ("3.11",)}


def _wheel(folder, name, version, py, abi, plat):
    """A valid wheel file (one module, METADATA, WHEEL, RECORD)."""
    dist = f"{re.sub(r'[-.]+', '_', name)}-{version}"
    files = {f"{name.lower()}_probe/__init__.py": b"VALUE = 1\n",
             f"{dist}.dist-info/METADATA": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n".encode(),
             f"{dist}.dist-info/WHEEL": f"Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: false\n"
                                        f"Tag: {py}-{abi}-{plat.split('.')[0]}\n".encode()}
    record = [f"{p},sha256={base64.urlsafe_b64encode(hashlib.sha256(d).digest()).rstrip(b'=').decode()},{len(d)}"
              for p, d in files.items()] + [f"{dist}.dist-info/RECORD,,"]
    path = folder / f"{dist}-{py}-{abi}-{plat}.whl"
    with zipfile.ZipFile(path, "w") as z:
        for p, d in files.items():
            z.writestr(p, d)
        z.writestr(f"{dist}.dist-info/RECORD", "\n".join(record) + "\n")
    return path


def _wheel_set(folder):
    folder.mkdir(parents=True, exist_ok=True)
    pins = dict(p.split("==") for p in addon.pinned())
    _wheel(folder, "trimesh", pins["trimesh"], "py3", "none", "any")
    for pure in ("tqdm", "joblib", "threadpoolctl", "narwhals", "cloudpickle"):
        _wheel(folder, pure, pins[pure], "py3", "none", "any")
    for platform, tag in TAGS.items():
        _wheel(folder, "rtree", pins["rtree"], "py3", "none", tag)  # one wheel, every Python 3
        for python in addon.pythons_for(platform):
            cp = "cp" + python.replace(".", "")
            for name in ("manifold3d", "scipy", "OpenEXR", "pillow", "scikit-learn"):
                plat = "macosx_12_0_arm64" if (name, platform) == ("scipy", "macos-arm64") else tag
                _wheel(folder, name.lower() if name == "OpenEXR" else name, pins[name], cp, cp, plat)
    return folder


def _blender_ext():
    spec = importlib.util.spec_from_file_location("blender_ext_for_test", addon.blender_ext_script())
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _installable(ext, wheel: str, platform: str, python: str) -> bool:
    """Blender's own rules (blender_ext's tag parsers, bl_pkg's install filter) for ``platform`` / ``python``."""
    if not ext.blender_platform_compatible_with_wheel_platform_from_filepath(platform, wheel):
        return False
    py_tag, abi_tag = wheel.rsplit("/", 1)[-1][:-4].split("-")[-3:-1]
    current = tuple(int(v) for v in python.split("."))
    stable = ext.python_versions_from_wheel_abi_tag(abi_tag, stable_only=True)
    for v in ext.python_versions_from_wheel_python_tag(py_tag):
        if len(v) == 1 and v[0] == current[0]:
            return True
        if len(v) == 2 and (v == current or ((current[0],) in stable and current >= v)):
            return True
    return False


def test_one_zip_per_platform_holds_every_needed_wheel_for_both_pythons(tmp_path):
    wheels = _wheel_set(tmp_path / "wheels")
    build = subprocess.run([sys.executable, "-m", "farm", "addon", "--out", str(tmp_path / "addon"), "--wheels",
                            str(wheels)], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    ext = _blender_ext()
    zips = sorted((tmp_path / "addon").glob("parcel3d-*.zip"))
    assert [z.name for z in zips] == sorted(f"parcel3d-0.1.0-{p.replace('-', '_')}.zip" for p in EXPECTED)
    source = tomllib.loads((tmp_path / "addon" / "stage" / "blender_manifest.toml").read_text())
    assert source["platforms"] == ["linux-x64", "windows-x64", "macos-arm64", "macos-x64"]
    assert source["blender_version_min"] == "4.5.0"
    for z in zips:
        with zipfile.ZipFile(z) as archive:
            names = set(archive.namelist())
            manifest = tomllib.loads(archive.read("blender_manifest.toml").decode())
        (platform,) = manifest["build"]["generated"]["platforms"]
        assert z.name.endswith(platform.replace("-", "_") + ".zip")
        listed = manifest["build"]["generated"]["wheels"]
        assert all(w.removeprefix("./") in names for w in listed), "listed wheel missing from the zip"
        assert {n for n in names if n.startswith("wheels/")} == {w.removeprefix("./") for w in listed}
        for python in EXPECTED[platform]:
            for package in ("trimesh", "manifold3d", "scipy", "OpenEXR", "pillow", "rtree", "tqdm"):
                found = [w for w in listed if w.rsplit("/", 1)[1].lower().startswith(package.lower() + "-")
                         and _installable(ext, w, platform, python)]
                assert found, f"{z.name}: no {package} wheel Blender would install for Python {python}"
        # the orchestration ships too: farm jobs need no checkout
        assert {"farm/__main__.py", "farm/blender_main.py", "farm/render/blender_worker.py"} <= names
        assert not any("__pycache__" in n for n in names)


def test_a_missing_wheel_is_a_one_line_error_naming_it(tmp_path):
    wheels = _wheel_set(tmp_path / "wheels")
    next(wheels.glob("scipy-*-cp313-cp313-win_amd64.whl")).unlink()
    build = subprocess.run([sys.executable, "-m", "farm", "addon", "--out", str(tmp_path / "addon"), "--wheels",
                            str(wheels)], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert build.returncode == 1
    assert build.stderr.strip() == f"error: {wheels}: no wheel of scipy for windows-x64 / Python 3.13"


def test_wheel_rules_match_blenders():
    ext = _blender_ext()
    cases = ["scipy-1.17.1-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
             "rtree-1.4.1-py3-none-macosx_10_9_x86_64.whl", "pillow-13.0.0-cp313-cp313-macosx_11_0_arm64.whl",
             "zxing_cpp-3.1.1-cp312-abi3-win_amd64.whl", "tqdm-4.70.1-py3-none-any.whl",
             "numpy-2.5.5-cp313-cp313-macosx_14_0_universal2.whl"]
    for wheel in cases:
        for platform in addon.PLATFORMS:
            for python in ("3.11", "3.13"):
                assert addon.wheel_serves(wheel, platform, python) == _installable(ext, wheel, platform, python), \
                    (wheel, platform, python)
