"""``python -m farm addon``: the installable Blender extension zips, built by Blender's own tool.

The add-on is staged under OUT/stage with the farm's orchestration (``farm/``, so an extension
installed from the zip alone can plan, render and bake: see ``ui/jobs.py``) and the wheels of the
packages the add-on and its farm jobs import that Blender does not bundle (it bundles numpy). pip
downloads them at build time for every platform and Python of :data:`PLATFORMS` / :data:`PYTHONS`;
the manifest gains ``platforms`` and ``wheels``, and ``blender_ext build --split-platforms`` (the
code behind ``blender --command extension build``) validates it and writes one zip per platform,
each holding that platform's wheels for both Pythons (cp311 for Blender 4.5 / 5.0, cp313 for 5.1+).
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from parcel3d.core.errors import Parcel3DError

from ..paths import ADDON_DIR, REPO_ROOT

#: What the add-on's code paths import beyond Blender's bundled numpy: the GUI and its farm jobs
#: (plan: catalog/variants/damage/boards/labels; render; bake). Not ray, matplotlib (release stats)
#: or pycocotools (core/release/rle.py encodes COCO RLE itself).
WHEEL_PACKAGES = ("trimesh", "manifold3d", "scipy", "OpenEXR", "pillow", "rtree", "tqdm",
                  "scikit-learn", "joblib", "threadpoolctl", "narwhals", "cloudpickle")  # sklearn: Quantify
#: Pythons of the supported Blenders: 3.11 (4.5 LTS, 5.0), 3.13 (5.1 and later).
PYTHONS = ("3.11", "3.13")
#: Blender platform -> pip platform tag sets to try in turn (oldest OS first, so a wheel needs the
#: oldest OS that has one). Blender 4.5+ on Linux needs glibc 2.28.
PLATFORMS = {
    "linux-x64": [("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_24_x86_64",
                   "manylinux_2_17_x86_64", "manylinux2014_x86_64")],
    "windows-x64": [("win_amd64",)],
    "macos-arm64": [(f"macosx_{v}_0_arm64",) for v in (11, 12, 13, 14)],
    "macos-x64": [(f"macosx_{v}_x86_64",) for v in ("10_9", "10_13", "11_0", "12_0", "13_0")],
}
#: Blender 4.5 LTS is the last Blender for Intel Macs: Python 3.11 only there.
PLATFORM_PYTHONS = {"macos-x64": ("3.11",)}

_WHEEL = re.compile(r"^(?P<name>[^-]+)-(?P<version>[^-]+)(-\d[^-]*)?-(?P<py>[^-]+)-(?P<abi>[^-]+)-(?P<plat>[^-]+)\.whl$")


def pythons_for(platform: str, pythons=PYTHONS) -> tuple[str, ...]:
    return tuple(v for v in PLATFORM_PYTHONS.get(platform, PYTHONS) if v in pythons)


def targets(only_platforms=None, only_pythons=None) -> dict[str, tuple[str, ...]]:
    """Blender platform -> Pythons to ship wheels for (all of them, or the ones asked for)."""
    for p in only_platforms or ():
        if p not in PLATFORMS:
            raise Parcel3DError(None, f"--platform {p!r} is not one of {', '.join(PLATFORMS)}")
    for v in only_pythons or ():
        if v not in PYTHONS:
            raise Parcel3DError(None, f"--python {v!r} is not one of {', '.join(PYTHONS)}")
    chosen = {p: pythons_for(p, only_pythons or PYTHONS) for p in PLATFORMS if not only_platforms or p in only_platforms}
    return {p: v for p, v in chosen.items() if v}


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


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def wheel_platforms(platform_tag: str) -> set[str]:
    """Blender platforms a wheel's platform tag (possibly compressed: ``a.b``) serves; {"any"} for pure wheels."""
    out = set()
    for tag in platform_tag.split("."):
        if tag == "any":
            return {"any"}
        arch = "x64" if tag.endswith(("_x86_64", "_amd64")) else "arm64" if tag.endswith(("_arm64", "_aarch64")) \
            else "universal2" if tag.endswith("_universal2") else None
        system = "linux" if tag.startswith(("manylinux", "musllinux", "linux")) else "windows" if tag.startswith("win") \
            else "macos" if tag.startswith("macosx") else None
        if system and arch == "universal2" and system == "macos":
            out |= {"macos-x64", "macos-arm64"}
        elif system and arch:
            out.add(f"{system}-{arch}")
    return out


def wheel_serves(filename: str, platform: str, python: str) -> bool:
    """Would Blender on ``platform`` with Python ``python`` ("3.11") install this wheel? (Its own rules.)"""
    m = _WHEEL.match(filename)
    if not m:
        return False
    plats = wheel_platforms(m["plat"])
    if "any" not in plats and platform not in plats:
        return False
    major, minor = (int(v) for v in python.split("."))
    for tag in m["py"].split("."):
        t = re.match(r"^(cp|py)(\d)(\d*)$", tag)
        if not t:
            continue
        if not t[3]:
            if int(t[2]) == major:
                return True
        elif (int(t[2]), int(t[3])) == (major, minor):
            return True
        elif m["abi"].startswith("abi3") and int(t[2]) == major and int(t[3]) <= minor:
            return True
    return False


def missing_wheels(filenames: list[str], wanted: dict[str, tuple[str, ...]] | None = None,
                   packages=WHEEL_PACKAGES) -> list[str]:
    """``package for platform / Python X`` for each needed wheel no file provides."""
    names = [f for f in filenames if _WHEEL.match(f)]
    out = []
    for platform, pythons in (targets() if wanted is None else wanted).items():
        for python in pythons:
            for package in packages:
                if not any(_norm(_WHEEL.match(f)["name"]) == _norm(package) and wheel_serves(f, platform, python)
                           for f in names):
                    out.append(f"{package} for {platform} / Python {python}")
    return out


def _pip_download(folder: Path, pin: str, python: str, tags: tuple[str, ...]) -> bool:
    platforms = [arg for tag in tags for arg in ("--platform", tag)]
    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check", "--only-binary=:all:",
           "--no-deps", "--python-version", python, *platforms, "--dest", str(folder), pin]
    return subprocess.run(cmd, capture_output=True, text=True).returncode == 0


def download_wheels(folder: Path, wanted: dict[str, tuple[str, ...]]) -> list[Path]:
    """The pinned wheels for every platform and Python into ``folder`` (kept: a rerun only checks)."""
    folder.mkdir(parents=True, exist_ok=True)
    failed = []
    for platform, pythons in wanted.items():
        for python in pythons:
            for package, pin in zip(WHEEL_PACKAGES, pinned()):
                have = [p.name for p in folder.glob("*.whl")]
                if not missing_wheels(have, {platform: (python,)}, (package,)):
                    continue
                if not any(_pip_download(folder, pin, python, tags) for tags in PLATFORMS[platform]):
                    failed.append(f"{pin} for {platform} / Python {python}")
    if failed:
        raise Parcel3DError(folder, "pip found no wheel of " + "; ".join(failed))
    return sorted(folder.glob("*.whl"))


def _manifest_with_wheels(text: str, wheels: list[Path], platforms: list[str]) -> str:
    if not wheels:
        return text
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    extra = (f"platforms = [{', '.join(repr(p) for p in platforms)}]\n" if platforms else "") + \
        f"wheels = [\n{listed},\n]\n"
    return text.replace("\n[permissions]", f"\n{extra.replace(chr(39), chr(34))}\n[permissions]", 1)


def build_addon(out: Path, wheels_dir: Path | None = None, download: bool = False,
                only_platforms: list[str] | None = None, only_pythons: list[str] | None = None) -> list[Path]:
    """Build ``OUT/parcel3d-<version>[-<platform>].zip`` (one per platform when wheels are platform-specific).

    ``only_platforms`` / ``only_pythons`` narrow :data:`PLATFORMS` / :data:`PYTHONS` (e.g. a quick build
    for this machine); wheels for other platforms or Pythons are then left out.
    """
    out = Path(out)
    wanted = targets(only_platforms, only_pythons)
    narrowed = bool(only_platforms or only_pythons)
    stage = out / "stage"
    shutil.rmtree(stage, ignore_errors=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ADDON_DIR / "parcel3d", stage, ignore=ignore)
    shutil.copytree(REPO_ROOT / "farm", stage / "farm", ignore=ignore)  # the orchestration, for farm jobs
    wheels: list[Path] = []
    if download:
        download_wheels(out / "wheels", wanted)
        wheels_dir = out / "wheels"
    if wheels_dir is not None:
        (stage / "wheels").mkdir()
        for w in sorted(Path(wheels_dir).glob("*.whl")):
            if narrowed and not any(wheel_serves(w.name, p, v) for p, vs in wanted.items() for v in vs):
                continue
            shutil.copy2(w, stage / "wheels" / w.name)
            wheels.append(w)
    platform_specific = {p for w in wheels if (m := _WHEEL.match(w.name)) for p in wheel_platforms(m["plat"])} - {"any"}
    platforms = list(wanted) if platform_specific else []  # platform wheels: every wanted platform needs its own
    missing = missing_wheels([w.name for w in wheels], {p: wanted[p] for p in platforms}) if platforms else []
    if missing:
        raise Parcel3DError(wheels_dir, "no wheel of " + "; ".join(missing))
    manifest = stage / "blender_manifest.toml"
    manifest.write_text(_manifest_with_wheels(manifest.read_text(), wheels, platforms))
    version = re.search(r'^version = "([^"]+)"', manifest.read_text(), re.M).group(1)
    target = out / f"parcel3d-{version}.zip"
    for old in out.glob(f"parcel3d-{version}*.zip"):
        old.unlink()
    cmd = [sys.executable, str(blender_ext_script()), "build", "--source-dir", str(stage),
           "--output-filepath", str(target)] + (["--split-platforms"] if platforms else [])
    proc = subprocess.run(cmd, capture_output=True, text=True)
    zips = [target] if not platforms else [out / f"parcel3d-{version}-{p.replace('-', '_')}.zip" for p in platforms]
    if proc.returncode or not all(z.is_file() for z in zips):
        raise Parcel3DError(manifest, f"Blender's extension build failed: {(proc.stdout + proc.stderr).strip()}")
    for z in zips:
        with zipfile.ZipFile(z) as archive:
            count = sum(n.startswith("wheels/") for n in archive.namelist())
        print(f"addon: {z} ({z.stat().st_size / 2**20:.1f} MiB, {count} wheels)")
    return zips
