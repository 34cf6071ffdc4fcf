"""plan / shard plumbing of the farm (no rendering)."""

import json
import subprocess
import sys
from pathlib import Path

from conftest import REPO

from farm.cli import shard_from_env
from farm.render.worker import read_specs


def test_plan_command_is_deterministic_and_skips_when_up_to_date(sample_pack, tmp_path):
    args = [sys.executable, "-m", "farm", "plan", "--out", str(tmp_path / "rel"), "--workers", "2",
            "--set", f'assets.gso=["{sample_pack}"]', "--set", "scenes.per_group=1",
            "--set", "textures.count=3", "--set", "textures.size=32", "--set", "scenes.damaged_fraction=0",
            "--set", "render.width=64", "--set", "render.height=48"]
    first = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    specs = (tmp_path / "rel/specs/scenes.jsonl").read_text().splitlines()
    assert len(specs) == 6 and all(json.loads(s)["render"]["width"] == 64 for s in specs)
    # the plan baked the boards and drew the label set it needs, and the specs use them
    assert len(json.loads((tmp_path / "rel/assets/textures/textures.json").read_text())["items"]) == 3
    assert (tmp_path / "rel/assets/labels/labels.json").is_file()
    looks = [json.loads(s) for s in specs]
    assert any(s["texture"]["kind"] == "cardboard" for s in looks) and any(s["decals"] for s in looks)
    again = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert "plan: up to date" in again.stdout
    assert "catalog: 0 scored, 24 unchanged" in again.stdout and "variants: 0 models built, 14 unchanged" in again.stdout
    three = subprocess.run(args + ["--num-shards", "3"], cwd=REPO, capture_output=True, text=True, timeout=300)
    shards = sorted((tmp_path / "rel/specs").glob("shard-*-of-00003.jsonl"))
    assert three.returncode == 0 and [p.name for p in shards][0] == "shard-00000-of-00003.jsonl"
    assert [l for p in shards for l in p.read_text().splitlines()] == specs[0::3] + specs[1::3] + specs[2::3]
    other = subprocess.run(args[:-2] + ["--set", "render.height=50"], cwd=REPO, capture_output=True, text=True,
                           timeout=300)
    assert "plan: 6 scenes" in other.stdout
    assert (tmp_path / "rel/specs/scenes.jsonl").read_text().splitlines() != specs


def test_shards_partition_the_plan(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text("".join(f'{{"i": {i}}}\n' for i in range(10)))
    shards = [read_specs(path, k, 3) for k in range(3)]
    lines = sorted(n for s in shards for n, _ in s)
    assert lines == list(range(1, 11)) and [n for n, _ in shards[1]] == [2, 5, 8]


def test_shard_from_scheduler_environment(monkeypatch):
    monkeypatch.delenv("SLURM_ARRAY_TASK_ID", raising=False)
    monkeypatch.delenv("JOB_COMPLETION_INDEX", raising=False)
    assert shard_from_env() == 0
    monkeypatch.setenv("JOB_COMPLETION_INDEX", "4")
    assert shard_from_env() == 4
    monkeypatch.setenv("SLURM_ARRAY_TASK_ID", "2")
    assert shard_from_env() == 2


def test_the_plan_stamp_follows_the_sampling_code(tmp_path, monkeypatch):
    """A change to how scenes are drawn (any core module) re-plans; a checkout elsewhere does not."""
    import shutil

    import parcel3d.core as core

    from farm.stages.plan import sampling_code

    here = sampling_code()
    copy = tmp_path / "core"
    shutil.copytree(Path(core.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(core, "__file__", str(copy / "__init__.py"))
    assert sampling_code() == here  # same code at another path: same stamp
    placement = copy / "scenes" / "placement.py"
    assert "OCCLUDER_TOL = 0.02" in placement.read_text()
    placement.write_text(placement.read_text().replace("OCCLUDER_TOL = 0.02", "OCCLUDER_TOL = 0.03"))
    assert sampling_code() != here


def test_a_bad_preset_stops_the_plan_before_any_stage(sample_pack, tmp_path):
    """A user preset that does not exist, or a shipped one with a bad value, is reported before the catalog runs."""
    base = [sys.executable, "-m", "farm", "plan", "--out", str(tmp_path / "rel"), "--workers", "1",
            "--set", f'assets.gso=["{sample_pack}"]']
    for extra, says in ((["--set", "damage.preset=user:no_such_preset"], "no_such_preset"),
                        (["--set", "textures.presets=[\"user:nor_this_one\"]"], "nor_this_one")):
        proc = subprocess.run(base + extra, cwd=REPO, capture_output=True, text=True, timeout=120,
                              env={**__import__("os").environ, "PARCEL3D_DATA": str(tmp_path / "data")})
        assert proc.returncode == 1, proc.stdout + proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], proc.stderr
        assert not (tmp_path / "rel" / "catalog.json").exists()  # nothing ran
        assert "catalog:" not in proc.stdout


def test_a_file_in_the_way_of_the_release_layout_is_one_line_before_any_stage(sample_pack, tmp_path):
    cases = {"logs": "is a file where the release needs a folder", "specs": "is a file where the release needs a folder",
             "assets": "is a file where the release needs a folder"}
    for name, says in cases.items():
        out = tmp_path / name / "rel"
        out.mkdir(parents=True)
        (out / name).write_text("in the way")
        proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--out", str(out), "--workers", "1",
                               "--set", f'assets.gso=["{sample_pack}"]'], cwd=REPO, capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.strip().splitlines() == [f"error: {out / name}: {says} (move it away)"]
        assert sorted(p.name for p in out.iterdir()) == [name]  # nothing else was written
    not_a_folder = tmp_path / "plain_file"
    not_a_folder.write_text("x")
    proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--out", str(not_a_folder),
                           "--set", f'assets.gso=["{sample_pack}"]'], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stderr.strip() == f"error: {not_a_folder}: is a file, not a release folder"
