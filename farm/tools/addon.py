"""``python -m farm addon``: the installable Blender extension zip, built by Blender's own tool.

The add-on is staged under OUT/stage with the wheels of the packages Blender does not bundle
(downloaded by pip for Blender's platform and Python), the manifest gains ``platforms`` and
``wheels``, and ``blender_ext build`` (the code behind ``blender --command extension build``)
validates and zips it.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

from parcel3d.core.errors import Parcel3DError

from ..paths import ADDON_DIR, REPO_ROOT

#: Packages the add-on imports that Blender 5.0 does not ship (it ships numpy).
WHEEL_PACKAGES = ("trimesh", "manifold3d", "scipy", "OpenEXR", "pycocotools", "pillow", "rtree",
                  "scikit-learn", "joblib", "threadpoolctl", "narwhals", "cloudpickle")  # sklearn: Quantify
#: Blender platform -> the pip platform tags its Python accepts (Blender 5.0 on Linux needs glibc 2.28).
PLATFORMS = {"linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_24_x86_64",
                           "manylinux_2_17_x86_64", "manylinux2014_x86_64")}


def blender_ext_script() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise Parcel3DError(None, "bpy is not installed: the extension is built with Blender's own blender_ext tool")
    found = sorted(Path(spec.origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise Parcel3DError(Path(spec.origin).parent, "has no blender_ext.py (scripts/addons_core/bl_pkg/cli)")
    return found[-1]


def pinned(packages=WHEEL_PACKAGES) -> list[str]:
    """``name==version`` from requirements.txt for each package."""
    pins = {}
    for line in (REPO_ROOT / "requirements.txt").read_text().splitlines():
        m = re.match(r"\s*([A-Za-z0-9_.\-]+)\s*==\s*([^\s#;]+)", line)
        if m:
            pins[m.group(1).lower()] = f"{m.group(1)}=={m.group(2)}"
    missing = [p for p in packages if p.lower() not in pins]
    if missing:
        raise Parcel3DError(REPO_ROOT / "requirements.txt", f"no pinned version for {', '.join(missing)}")
    return [pins[p.lower()] for p in packages]


def download_wheels(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    for tags in PLATFORMS.values():
        platforms = [arg for tag in tags for arg in ("--platform", tag)]
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:", "--no-deps",
               "--python-version", "3.11", *platforms, "--dest", str(folder), *pinned()]
        if subprocess.run(cmd).returncode:
            raise Parcel3DError(folder, "pip could not download the wheels (see above)")
    return sorted(folder.glob("*.whl"))


def _manifest_with_wheels(text: str, wheels: list[Path]) -> str:
    if not wheels:
        return text
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    extra = f'platforms = {list(PLATFORMS)!r}\nwheels = [\n{listed},\n]\n'.replace("'", '"')
    return text.replace("\n[permissions]", f"\n{extra}\n[permissions]", 1)


def build_addon(out: Path, wheels_dir: Path | None = None, download: bool = False) -> Path:
    """Build ``OUT/parcel3d-<version>.zip``; returns its path."""
    out = Path(out)
    stage = out / "stage"
    shutil.rmtree(stage, ignore_errors=True)
    shutil.copytree(ADDON_DIR / "parcel3d", stage, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    wheels: list[Path] = []
    if download:
        download_wheels(out / "wheels")
        wheels_dir = out / "wheels"
    if wheels_dir is not None:
        (stage / "wheels").mkdir()
        for w in sorted(Path(wheels_dir).glob("*.whl")):
            shutil.copy2(w, stage / "wheels" / w.name)
            wheels.append(w)
    manifest = stage / "blender_manifest.toml"
    manifest.write_text(_manifest_with_wheels(manifest.read_text(), wheels))
    version = re.search(r'^version = "([^"]+)"', manifest.read_text(), re.M).group(1)
    target = out / f"parcel3d-{version}.zip"
    target.unlink(missing_ok=True)
    proc = subprocess.run([sys.executable, str(blender_ext_script()), "build", "--source-dir", str(stage),
                           "--output-filepath", str(target)], capture_output=True, text=True)
    if proc.returncode or not target.is_file():
        raise Parcel3DError(manifest, f"Blender's extension build failed: {(proc.stdout + proc.stderr).strip()}")
    print(f"addon: {target} ({target.stat().st_size / 2**20:.1f} MiB, {len(wheels)} wheels)")
    return target
