"""What the render tests share: six tiny specs, a planned copy to render into, the farm CLI, and the
outputs a release promises to reproduce (with a one-worker local render as the reference)."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, copy_release, planner, tiny_manifest
from PIL import Image

from farm.stages.plan import plan_specs, write_specs
from parcel3d.core.io import exr


@pytest.fixture(scope="session")
def spec_file(planned, demo_recipe, tmp_path_factory):
    """Six tiny specs (64x48, 1 sample) of the planned release, in a file outside it."""
    m = tiny_manifest(demo_recipe, width=64, height=48, samples=1)
    m = m.with_values({"scenes.per_group": 1, "scenes.damaged_fraction": 0.0})
    m = m.with_values({"textures.count": 3})
    path = tmp_path_factory.mktemp("plan") / "scenes.jsonl"
    write_specs(plan_specs(planner(planned, m)), path)
    return path


def planned_copy(planned, folder, spec_file):
    """A fresh copy of the planned release whose plan is ``spec_file`` (rendered from its assets)."""
    out = copy_release(planned, folder)
    (out / "specs" / "scenes.jsonl").unlink()  # a hard link into the shared release: replace, never edit
    shutil.copyfile(spec_file, out / "specs" / "scenes.jsonl")
    return out


def farm(*args, timeout=600, **kw):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, **kw)


def render(out, spec_file, *extra, **kw):
    return farm("render", "--out", out, "--specs", spec_file, *extra, **kw)


def outputs(out: Path) -> dict:
    """Everything a release promises to reproduce: merged JSON bytes and scene pixels."""
    assert farm("merge", "--out", out).returncode == 0
    result = {p.name: p.read_bytes() for p in sorted(out.glob("Parcel3D_*.json"))}
    for folder in sorted((out / "scenes").glob("*/*")):
        rel = folder.relative_to(out)
        result[f"{rel}/rgb"] = np.asarray(Image.open(folder / "rgb.png")).tobytes()
        result[f"{rel}/mask"] = np.asarray(Image.open(folder / "mask.png")).tobytes()
        result[f"{rel}/depth"] = exr.read_depth(folder / "depth.exr").tobytes()
        result[f"{rel}/annotations"] = (folder / "annotations.json").read_bytes()
    return result


@pytest.fixture(scope="session")
def reference(spec_file, planned, tmp_path_factory):
    out = planned_copy(planned, tmp_path_factory.mktemp("one_shard") / "rel", spec_file)
    proc = render(out, spec_file, "--workers", "1")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "render: 6 rendered, 0 already done, 0 failed" in proc.stdout
    return outputs(out)


