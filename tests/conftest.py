"""Shared fixtures: the sample pack, its catalog, a planned tiny release, ../shared, a clean Blender session."""

from __future__ import annotations

import copy
import os
import shutil
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy: see farm/__init__.py
    os.environ.setdefault(_var, "1")
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
import farm  # noqa: E402,F401  (puts blender_addon/ on sys.path)

SHARED = REPO.parent / "shared"
os.environ.setdefault("PARCEL3D_NO_PROGRESS", "1")
# the add-on's data folder (user presets, artwork, extracted models) for this test session, not ~/Parcel3D
import tempfile  # noqa: E402

# and each pytest-xdist worker its own (the workers inherit the controller's, which they would share)
_DATA_OWNER = os.environ.get("PYTEST_XDIST_WORKER", "controller")
if "PARCEL3D_DATA" not in os.environ or os.environ.get("PARCEL3D_TEST_DATA_OWNER", _DATA_OWNER) != _DATA_OWNER:
    os.environ["PARCEL3D_DATA"] = tempfile.mkdtemp(prefix="parcel3d-data-")
    os.environ["PARCEL3D_TEST_DATA_OWNER"] = _DATA_OWNER


#: the render tests' shared fixtures (six tiny specs and their one-worker reference render), once per session
pytest_plugins = ["render_fixtures"]


def pytest_configure(config):
    config.addinivalue_line("markers", "blender: needs the bpy module (Blender as a Python module)")


#: Test files that start Ray: they share one pytest-xdist worker (two Ray instances on one machine
#: would find each other's sessions).
RAY_FILES = {"test_ray_cluster.py", "test_farm_render.py"}


#: The costliest files (measured with --durations), started first so no worker is left with one of
#: them at the end while the others idle; only an order, so a stale list costs time, never a test.
COSTLIEST_FIRST = ("test_farm_render.py", "test_ray_cluster.py", "test_staleness.py", "test_split_leakage.py",
                   "test_relocation.py", "test_hardening_release.py", "test_hardening_ml.py", "test_punctures.py",
                   "test_damage.py", "test_addon_standalone.py")


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``make test`` runs ``-n auto --dist loadgroup``), each test file stays on
    one worker, so its module fixtures are built once; the Ray files form one group."""
    rank = {name: k for k, name in enumerate(COSTLIEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's own order is kept
    for item in items:
        item.add_marker(pytest.mark.xdist_group("ray" if item.path.name in RAY_FILES else item.path.name))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} is absent (real GSO/reference material lives there)")
    return SHARED


@pytest.fixture(scope="session")
def sample_pack(tmp_path_factory) -> Path:
    from farm.tools.samplepack import build_sample_pack

    return build_sample_pack(tmp_path_factory.mktemp("pack") / "sample_pack", quiet=True)


@pytest.fixture(scope="session")
def demo_recipe(sample_pack):
    """The repository's manifest with the test session's sample pack as its GSO root."""
    from parcel3d.core.config.manifest import load_recipe

    return load_recipe(REPO / "recipes" / "demo.json", [f'assets.gso=["{sample_pack}"]'])


@pytest.fixture(scope="session")
def sample_catalog(sample_pack, demo_recipe, tmp_path_factory) -> tuple[Path, dict]:
    from farm.stages.catalog import run_catalog

    out = tmp_path_factory.mktemp("catalog") / "catalog.json"
    doc = run_catalog([str(sample_pack)], out, demo_recipe, workers=2)
    doc.pop("_stats")
    return out, doc


@pytest.fixture
def blender():
    """A bpy session reset to an empty factory file, with the add-on registered, around each test."""
    bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    import parcel3d

    from parcel3d.core.config.presets import USER_PRESETS_ENV

    user_presets = os.environ.get(USER_PRESETS_ENV)  # the add-on sets it for the farm jobs it starts
    bpy.ops.wm.read_factory_settings(use_empty=True)
    parcel3d.register()
    try:
        yield bpy
    finally:
        parcel3d.unregister()
        bpy.ops.wm.read_factory_settings(use_empty=True)
        if user_presets is None:
            os.environ.pop(USER_PRESETS_ENV, None)
        else:
            os.environ[USER_PRESETS_ENV] = user_presets


@pytest.fixture(scope="session")
def sample_variants(sample_catalog, demo_recipe, tmp_path_factory) -> Path:
    from farm.stages.variants import run_variants

    out = tmp_path_factory.mktemp("variants") / "scaled"
    run_variants(sample_catalog[0], out, demo_recipe, workers=2)
    return out


def tiny_manifest(demo_recipe, **render):
    """The demo recipe at test size: 160x120, 2 samples (or ``render`` keys), 2 scenes per group."""
    values = {"render.width": 160, "render.height": 120, "render.samples": 2, "scenes.per_group": 2}
    values.update({f"render.{k}": v for k, v in render.items()})
    return demo_recipe.with_values(values, "a test")


def rehash(spec: dict) -> dict:
    """A spec edited by a test, made valid again (assets listed, hash recomputed)."""
    from parcel3d.core.scenes.spec import referenced_assets, with_hash

    spec = copy.deepcopy(spec)
    known = spec.get("assets", {})
    spec["assets"] = {i: known[i] for i in sorted(referenced_assets(spec)) if i in known}
    return with_hash(spec)


def write_manifest(path: Path, manifest) -> Path:
    """A manifest file of a recipe (``Recipe``) or of a plain dict of keys."""
    import json

    doc = manifest.to_dict() if hasattr(manifest, "to_dict") else manifest
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({k: v for k, v in doc.items() if not k.startswith("_")}))
    return Path(path)


def plan_release(out: Path, manifest: dict, workers: int = 2, env: dict | None = None) -> Path:
    """Run the real plan (every asset stage) into ``out``, as a user would: ``python -m farm plan``
    in its own process (a test process that imported bpy must not fork Blender workers)."""
    import subprocess

    path = write_manifest(Path(out).parent / f"{Path(out).name}.manifest.json", manifest)
    proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--manifest", str(path), "--out", str(out),
                           "--workers", str(workers)], cwd=REPO, capture_output=True, text=True, timeout=900,
                          env={**os.environ, **(env or {})})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return Path(out)


def _link_or_copy(src: str, dst: str) -> None:
    """Hard-link big files (meshes, images: cheap), copy documents a test may edit in place."""
    if src.endswith((".json", ".jsonl", ".mtl")):
        shutil.copy2(src, dst)
    else:
        os.link(src, dst)


def copy_release(src: Path, dst: Path) -> Path:
    """A planned release's catalog, assets and specs in a new folder, no scenes."""
    for name in ("catalog.json", "assets", "specs", "extracted"):
        s = Path(src) / name
        if s.is_dir():
            shutil.copytree(s, Path(dst) / name, copy_function=_link_or_copy)
        elif s.is_file():
            Path(dst).mkdir(parents=True, exist_ok=True)
            _link_or_copy(str(s), str(Path(dst) / name))
    return Path(dst)


def add_env_asset(release: Path, path: Path, name: str) -> tuple[str, str]:
    """Put a copy of an environment map into a release's registry as plan would; (asset id, its sha256)."""
    import json

    from parcel3d.core.io.hashing import sha256_file
    from parcel3d.core.assets.registry import _asset

    target = Path(release) / "assets" / "envmaps" / f"{name}{Path(path).suffix}"
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(path, target)
    doc = json.loads((Path(release) / "assets/registry.json").read_text())
    doc["assets"][f"env:{name}"] = _asset("env", "shared", {"image": (target.relative_to(release).as_posix(),
                                                                     sha256_file(target))}, size=[1, 1])
    (Path(release) / "assets/registry.json").write_text(json.dumps(doc))
    return f"env:{name}", doc["assets"][f"env:{name}"]["sha256"]


def with_env_map(spec: dict, env_id: str, digest: str, strength: float = 1.0, rotation_deg: float = 0.0) -> dict:
    """``spec`` lit by environment map asset ``env_id`` (its hash recomputed)."""
    out = {**spec, "assets": {k: v for k, v in spec["assets"].items() if not k.startswith("env:")} | {env_id: digest},
           "environment": {"kind": "map", "asset": env_id, "strength": strength, "rotation_deg": rotation_deg,
                           "normalised_from": None}}
    return rehash(out)


def read_plan(release: Path) -> list[dict]:
    import json

    return [json.loads(line) for line in (Path(release) / "specs" / "scenes.jsonl").read_text().splitlines()]


def write_plan(release: Path, specs: list[dict]) -> Path:
    from farm.stages.plan import write_specs

    path = Path(release) / "specs" / "scenes.jsonl"
    write_specs(specs, path)
    return path


@pytest.fixture(scope="session")
def planned(demo_recipe, tmp_path_factory) -> Path:
    """A planned tiny release of the sample pack: one intact scene per group (160x120, 4 samples),
    3 boards at 64 px and the decal artwork; no damage (see test_damage for damaged scenes)."""
    m = tiny_manifest(demo_recipe, samples=4).with_values(
        {"scenes.per_group": 1, "scenes.damaged_fraction": 0.0, "textures.count": 3, "textures.size": 64,
         "textures.composite_size": 256})
    return plan_release(tmp_path_factory.mktemp("planned") / "release", m)


@pytest.fixture(scope="session")
def specs(planned) -> list[dict]:
    """The planned release's specs (one per group)."""
    return read_plan(planned)


@pytest.fixture(scope="session")
def release(planned, specs, tmp_path_factory):
    """Three scenes rendered by the worker (the third without distractors) and merged."""
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    from farm.release.commands import run_merge
    from farm.render.worker import run_worker

    out = copy_release(planned, tmp_path_factory.mktemp("release") / "rel")
    chosen = [specs[0], specs[1], rehash({**copy.deepcopy(specs[2]), "distractors": []})]
    write_plan(out, chosen)
    summary = run_worker(out / "specs" / "scenes.jsonl", out)
    assert summary["failed"] == [] and summary["rendered"] == 3
    run_merge(out)
    return out, chosen


def planner(release: Path, recipe, preset: str | dict = "paper"):
    """A scene planner over a planned release's registry with another recipe (no stage reruns)."""
    from parcel3d.core.config.presets import load_preset
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.scenes.plan import ScenePlanner

    preset = load_preset("scenes", preset) if isinstance(preset, str) else preset
    return ScenePlanner(Registry.load(release), recipe, preset)


def resolved(release: Path, spec: dict):
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.assets.spec_files import resolve

    return resolve(spec, Registry.load(release))
