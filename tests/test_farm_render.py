"""The farm's render backends: shard invariance, crash/kill recovery, bad output folders, Ray, release."""

import json
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO
from PIL import Image
from render_fixtures import farm, outputs, planned_copy, render

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


@pytest.fixture
def tmp_path(planned, spec_file, tmp_path):
    return planned_copy(planned, tmp_path / "rel", spec_file)


def test_three_shards_equal_one_shard(reference, spec_file, tmp_path):
    for shard in range(3):
        proc = render(tmp_path, spec_file, "--shard", shard, "--num-shards", 3, "--workers", 2)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    assert outputs(tmp_path) == reference


def test_shard_from_slurm_environment(spec_file, tmp_path):
    env = {**os.environ, "SLURM_ARRAY_TASK_ID": "2"}
    proc = render(tmp_path, spec_file, "--num-shards", 3, "--workers", 1, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = spec_file.read_text().splitlines()
    expected = sorted(json.loads(lines[i])["scene_id"] for i in (2, 5))  # lines i with i % 3 == 2
    done = sorted(p.parent.name for p in (tmp_path / "scenes").glob("*/*/_complete.json"))
    assert done == expected


def _wait_for(predicate, timeout=120):
    end = time.time() + timeout
    while time.time() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_sigkill_mid_run_then_rerun_equals_uninterrupted(reference, spec_file, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "farm", "render", "--out", str(tmp_path), "--specs", str(spec_file),
                             "--workers", "1"], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    done = lambda: len(list((tmp_path / "scenes").glob("*/*/_complete.json")))
    assert _wait_for(lambda: done() >= 2)
    os.killpg(proc.pid, signal.SIGKILL)  # the farm and its Blender worker, mid-scene
    proc.wait()
    assert done() < 6
    again = render(tmp_path, spec_file, "--workers", "1")
    assert again.returncode == 0
    assert "already done" in again.stdout and "0 failed" in again.stdout
    assert outputs(tmp_path) == reference
    assert not list((tmp_path / "scenes").glob("*/.*"))  # no partial folder left


def test_ctrl_c_stops_after_the_scene_in_hand_and_a_rerun_completes(reference, spec_file, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "farm", "render", "--out", str(tmp_path), "--specs", str(spec_file),
                             "--workers", "1"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    done = lambda: len(list((tmp_path / "scenes").glob("*/*/_complete.json")))
    assert _wait_for(lambda: done() >= 1)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the farm and its worker (a cancelled GUI job does this)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "stopping after the current item" in stderr and "interrupted; finished items are kept" in stderr
    stopped_at = done()
    assert 1 <= stopped_at < 6 and "0 failed" in stdout  # the scene in hand was finished, not cut short
    assert not list((tmp_path / "scenes").glob("*/.*"))
    again = render(tmp_path, spec_file, "--workers", "1")
    assert again.returncode == 0 and f"{stopped_at} already done" in again.stdout
    assert outputs(tmp_path) == reference


def _children(pid: int) -> list[int]:
    """Child processes of ``pid``, whichever of its threads started them."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def test_crashed_worker_is_restarted_and_its_scene_retried(reference, spec_file, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "farm", "render", "--out", str(tmp_path), "--specs", str(spec_file),
                             "--workers", "1"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert _wait_for(lambda: len(list((tmp_path / "scenes").glob("*/*/_complete.json"))) >= 1)
    workers = _children(proc.pid)
    assert workers
    os.kill(workers[0], signal.SIGKILL)
    stdout, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, stdout
    # the killed worker may have finished its scene before its answer reached the pool: the retry then
    # finds it done (a scene is done by its marker, never by the message)
    counts = re.search(r"render: (\d+) rendered, (\d+) already done, (\d+) failed", stdout)
    assert counts and int(counts[1]) + int(counts[2]) == 6 and int(counts[3]) == 0, stdout
    assert int(counts[2]) <= 1
    assert outputs(tmp_path) == reference


def test_unwritable_output_folder_is_a_clear_error(spec_file, tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("x")
    proc = render(blocker / "release", spec_file, "--workers", "1")
    assert proc.returncode == 1
    assert f"{blocker / 'release'}: output folder is not writable" in proc.stderr


def _small_file_limit():
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))  # a disk that fills after 20 kB per file


def test_full_disk_fails_scenes_cleanly(spec_file, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "farm", "render", "--out", str(tmp_path), "--specs", str(spec_file),
                           "--workers", "1"], cwd=REPO, capture_output=True, text=True, timeout=600,
                          preexec_fn=_small_file_limit)
    assert proc.returncode == 1
    assert "6 failed" in proc.stdout
    failures = [l for l in proc.stdout.splitlines() if l.startswith("  ")]
    assert all(str(spec_file) in l for l in failures) and any("large" in l or "space" in l for l in failures), proc.stdout
    assert not list((tmp_path / "scenes").glob("*/*/_complete.json"))
    assert not list((tmp_path / "scenes").glob("*/.*"))  # nothing half-written left behind


def test_ray_backend_equals_local(reference, spec_file, tmp_path):
    pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")
    proc = render(tmp_path, spec_file, "--backend", "ray", "--workers", 2)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "render: 6 rendered" in proc.stdout
    assert outputs(tmp_path) == reference


def test_release_files(spec_file, tmp_path):
    from conftest import write_plan

    specs = [json.loads(line) for line in spec_file.read_text().splitlines()]
    write_plan(tmp_path, specs[:4])  # the release's plan: four of the six scenes
    assert render(tmp_path, spec_file, "--workers", "2").returncode == 0  # all six rendered
    proc = farm("release", "--out", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    check = subprocess.run(["sha256sum", "-c", "--quiet", "SHA256SUMS"], cwd=tmp_path, capture_output=True, text=True)
    assert check.returncode == 0, check.stdout
    listed = (tmp_path / "SHA256SUMS").read_text()
    assert "Parcel3D_train.json" in listed and "stats/elevation.png" in listed and "logs/" not in listed
    assert "ignored 2 scene folders not in the current plan" in proc.stdout
    costs = proc.stdout[proc.stdout.index("cost by stage"):]  # the release ends with what each stage cost
    assert re.search(r"render +render shard 0/1 +\d+\.\d s", costs) and re.search(r"release +\(total\) +\d+\.\d s", costs)
    assert sum(json.loads(p.read_text())["images"].__len__() for p in tmp_path.glob("Parcel3D_*.json")) == 4
    assert not any(s["scene_id"] in listed for s in specs[4:])  # scenes of no plan are not part of the release
    sheet = (tmp_path / "DATASHEET.md").read_text()
    from importlib.metadata import version

    assert "| train |" in sheet and "CC0-1.0" in sheet and "bpy" in sheet and f"Blender: {version('bpy')}" in sheet
    assert "Render devices: CPU (" in sheet
    fractions = json.loads((tmp_path / "specs" / "manifest.json").read_text())["catalog"]["splits"]
    assert (f"is split train / validation / test ({fractions['train']} / {fractions['validation']} / "
            f"{fractions['test']})") in sheet
    assert Image.open(tmp_path / "preview.jpg").size[0] == 3 * 360
    first = (tmp_path / "stats/elevation.png").read_bytes()
    assert farm("stats", "--out", tmp_path).returncode == 0
    assert (tmp_path / "stats/elevation.png").read_bytes() == first  # deterministic plots
    # a tampered file is caught by the release's checks
    target = next((tmp_path / "scenes").glob("*/*/mask.png"))
    target.write_bytes(target.read_bytes()[:-10])
    broken = farm("release", "--out", tmp_path)
    assert broken.returncode == 1 and "checksum differs" in broken.stdout


def test_missing_blender_binary_fails_every_scene_loudly(spec_file, tmp_path):
    proc = render(tmp_path, spec_file, "--workers", "1", "--blender", tmp_path / "no-such-blender")
    assert proc.returncode == 1
    assert "0 rendered, 0 already done, 6 failed" in proc.stdout and "no render worker" in proc.stdout
