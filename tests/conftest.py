"""Shared fixtures: the sample pack, its catalog, ../shared, and a clean Blender session."""

from __future__ import annotations

import os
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


def pytest_configure(config):
    config.addinivalue_line("markers", "blender: needs the bpy module (Blender as a Python module)")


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
def demo_manifest() -> dict:
    from parcel3d.core.manifest import load_manifest

    return load_manifest(REPO / "manifest.json")


@pytest.fixture(scope="session")
def sample_catalog(sample_pack, demo_manifest, tmp_path_factory) -> tuple[Path, dict]:
    from farm.stages.catalog import run_catalog

    out = tmp_path_factory.mktemp("catalog") / "catalog.json"
    doc = run_catalog([str(sample_pack)], out, demo_manifest, workers=2)
    return out, doc


@pytest.fixture
def blender():
    """A bpy session reset to an empty factory file, with the add-on registered, around each test."""
    bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    import parcel3d

    bpy.ops.wm.read_factory_settings(use_empty=True)
    parcel3d.register()
    try:
        yield bpy
    finally:
        parcel3d.unregister()
        bpy.ops.wm.read_factory_settings(use_empty=True)


@pytest.fixture(scope="session")
def sample_variants(sample_catalog, demo_manifest, tmp_path_factory) -> Path:
    from farm.stages.variants import run_variants

    out = tmp_path_factory.mktemp("variants") / "scaled"
    run_variants(sample_catalog[0], out, demo_manifest, workers=2)
    return out


def tiny_manifest(demo_manifest: dict, **render) -> dict:
    import copy

    m = copy.deepcopy(demo_manifest)
    m["render"].update({"width": 160, "height": 120, "samples": 2, **render})
    m["scenes"]["per_group"] = 2
    return m


def rehash(spec: dict) -> dict:
    from parcel3d.core.spec import spec_hash

    spec["hash"] = spec_hash(spec)
    return spec


@pytest.fixture(scope="session")
def specs(sample_catalog, sample_variants, demo_manifest):
    """One tiny scene spec per group (160x120, 4 samples)."""
    from farm.stages.plan import plan_specs

    m = tiny_manifest(demo_manifest, samples=4)
    m["scenes"]["per_group"] = 1
    return plan_specs(sample_catalog[1], sample_variants, m)


@pytest.fixture(scope="session")
def release(specs, tmp_path_factory):
    """Three scenes rendered by the worker (the third without distractors) and merged."""
    import copy

    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    from farm.stages.plan import write_specs
    from farm.release.commands import run_merge
    from farm.render.worker import run_worker

    out = tmp_path_factory.mktemp("release")
    chosen = [specs[0], specs[1], rehash({**copy.deepcopy(specs[2]), "distractors": []})]
    write_specs(chosen, out / "specs" / "scenes.jsonl")
    summary = run_worker(out / "specs" / "scenes.jsonl", out)
    assert summary["failed"] == [] and summary["rendered"] == 3
    run_merge(out)
    return out, chosen
