"""The project installed (``make venv``: editable) works from any folder, not only from the checkout.

Every command runs in a temporary folder outside the checkout, without PYTHONPATH, so nothing but
the installation can put ``farm`` and ``parcel3d`` on the path.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

from conftest import REPO

COMMANDS = ("samplepack", "catalog", "variants", "damage", "textures", "envmaps", "plan", "render", "merge",
            "validate", "release", "addon", "evaluate")
#: the console script of [project.scripts], installed beside this interpreter (the venv's bin/)
SCRIPT = Path(sys.executable).parent / ("parcel3d.exe" if os.name == "nt" else "parcel3d")


def _env() -> dict:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}


def _run(argv: list, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    assert not Path(cwd).resolve().is_relative_to(REPO.resolve())
    return subprocess.run([str(a) for a in argv], cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=timeout)


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def _lists_commands(text: str) -> None:
    for command in COMMANDS:
        assert f"\n    {command} " in text or f"\n    {command}\n" in text, f"{command!r} not in the help:\n{text}"


def test_python_m_farm_outside_the_checkout(tmp_path):
    proc = _run([sys.executable, "-m", "farm", "--help"], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    _lists_commands(proc.stdout)


def test_console_script_runs_the_farm_commands(tmp_path):
    assert SCRIPT.is_file(), f"{SCRIPT} is missing: is the project installed (make venv)?"
    assert _pyproject()["project"]["scripts"]["parcel3d"] == "farm.cli:main"
    proc = _run([SCRIPT, "--help"], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    _lists_commands(proc.stdout)
    same = _run([sys.executable, "-m", "farm", "--help"], tmp_path)
    assert proc.stdout.replace("usage: parcel3d", "usage: python -m farm") == same.stdout  # one command line, two names
    assert proc.stdout.startswith("usage: parcel3d")  # named as it was called
    plan = _run([SCRIPT, "plan", "--help"], tmp_path)
    assert plan.returncode == 0, plan.stdout + plan.stderr
    assert "--manifest" in plan.stdout and "--out" in plan.stdout
    # no command: the help, and main()'s exit code reaches the shell
    bare = _run([SCRIPT], tmp_path)
    assert bare.returncode == 2 and "catalog" in bare.stdout, bare.stdout + bare.stderr


def test_installed_version_is_pyproject_version():
    assert metadata.version("parcel3d-factory") == _pyproject()["project"]["version"]


PROBE = r"""
import importlib.util, json, sys
found = {name: importlib.util.find_spec(name).origin for name in ("parcel3d", "farm")}  # before farm touches sys.path
import parcel3d, farm
print(json.dumps({"found": found, "parcel3d": parcel3d.__file__, "farm": farm.__file__}))
"""


def test_editable_install_points_at_the_checkout(tmp_path):
    proc = _run([sys.executable, "-c", PROBE], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout.splitlines()[-1])
    addon, farm_dir = (REPO / "blender_addon" / "parcel3d").resolve(), (REPO / "farm").resolve()
    for origin in (report["found"]["parcel3d"], report["parcel3d"]):
        assert Path(origin).resolve() == addon / "__init__.py"
    for origin in (report["found"]["farm"], report["farm"]):
        assert Path(origin).resolve() == farm_dir / "__init__.py"
    assert (addon / "presets" / "scenes" / "paper.json").is_file()  # what core/config/presets.py reads


def test_wheel_holds_both_packages_and_their_data(tmp_path):
    """A regular (non-editable) build: every module of farm/ and blender_addon/parcel3d/, the presets and
    the extension manifest, under their import names; nothing else of the checkout. Built from a copy,
    so the checkout gets no build/ or *.egg-info."""
    src = tmp_path / "src"
    junk = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "dist")
    src.mkdir()
    shutil.copy2(REPO / "pyproject.toml", src / "pyproject.toml")
    shutil.copytree(REPO / "farm", src / "farm", ignore=junk)
    shutil.copytree(REPO / "blender_addon", src / "blender_addon", ignore=junk)
    proc = _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--disable-pip-version-check", "--no-index",
                 "--no-deps", "--no-build-isolation", "--wheel-dir", tmp_path / "wheel", src], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (wheel,) = (tmp_path / "wheel").glob("parcel3d_factory-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        entry_points = next(z.read(n).decode() for n in names if n.endswith(".dist-info/entry_points.txt"))
    expected = {f"farm/{p.relative_to(src / 'farm').as_posix()}" for p in (src / "farm").rglob("*.py")}
    addon = src / "blender_addon" / "parcel3d"
    expected |= {f"parcel3d/{p.relative_to(addon).as_posix()}" for p in addon.rglob("*.py")}
    expected |= {f"parcel3d/{p.relative_to(addon).as_posix()}" for p in addon.glob("presets/**/*.json")}
    expected |= {"parcel3d/blender_manifest.toml", "parcel3d/presets/README.md"}
    assert len([n for n in expected if n.startswith("parcel3d/presets/") and n.endswith(".json")]) >= 3
    assert expected - names == set()
    assert {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")} == {"farm", "parcel3d"}
    assert "parcel3d = farm.cli:main" in entry_points


BUNDLED_PROBE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])  # what farm/blender_main.py does: the extension folder first
import farm, parcel3d
import farm.paths
print(json.dumps({"farm": farm.__file__, "parcel3d": parcel3d.__file__, "bundled_in": str(farm.paths.BUNDLED_IN)}))
"""


def test_farm_bundled_in_the_extension_wins_over_the_install(tmp_path):
    """The extension's layout (the add-on package with farm/ inside, as ``farm addon`` stages it): its own
    farm and add-on are the ones imported, even with the editable install on the same interpreter."""
    ext = tmp_path / "extension"
    junk = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(REPO / "blender_addon" / "parcel3d", ext, ignore=junk)
    shutil.copytree(REPO / "farm", ext / "farm", ignore=junk)
    proc = _run([sys.executable, "-c", BUNDLED_PROBE, ext], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout.splitlines()[-1])
    got = {k: Path(v).resolve() for k, v in report.items()}
    assert got == {"farm": ext.resolve() / "farm" / "__init__.py", "parcel3d": ext.resolve() / "__init__.py",
                   "bundled_in": ext.resolve()}
