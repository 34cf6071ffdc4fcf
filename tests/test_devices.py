"""Render devices: selection, pinning and fallback (fake device lists), then the real thing on this CPU-only box."""

import json
import subprocess
import sys

import pytest
from conftest import REPO

from parcel3d.core.config import devices
from parcel3d.core.errors import ConfigError

TWO_NVIDIA = {"OPTIX": [{"id": "CUDA_RTX_0000:01:00_OptiX", "name": "NVIDIA RTX A6000"},
                        {"id": "CUDA_RTX_0000:02:00_OptiX", "name": "NVIDIA RTX A6000"}],
              "CUDA": [{"id": "CUDA_RTX_0000:01:00", "name": "NVIDIA RTX A6000"},
                       {"id": "CUDA_RTX_0000:02:00", "name": "NVIDIA RTX A6000"}],
              "HIP": [], "ONEAPI": []}
NO_GPU = {"OPTIX": [], "CUDA": [], "HIP": [], "ONEAPI": []}  # Linux build, no driver: METAL is not built in


def test_backends_are_tried_in_the_documented_order():
    assert devices.BACKENDS == ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")
    assert devices.choose("gpu", TWO_NVIDIA).backend == "OPTIX"  # OptiX before CUDA for the same cards
    amd = {**NO_GPU, "HIP": [{"id": "HIP_0", "name": "AMD Radeon PRO W7900"}]}
    assert devices.choose("auto", amd).backend == "HIP"
    mac = {"METAL": [{"id": "METAL_M2", "name": "Apple M2 Max"}]}
    assert devices.choose("gpu", mac) == devices.Choice("gpu", "METAL", ({"id": "METAL_M2", "name": "Apple M2 Max"},))
    intel_and_amd = {**NO_GPU, "HIP": [{"id": "HIP_0", "name": "AMD"}], "ONEAPI": [{"id": "ONE_0", "name": "Arc"}]}
    assert devices.choose("gpu", intel_and_amd).backend == "HIP"
    assert devices.choose("cpu", TWO_NVIDIA) == devices.Choice("cpu")  # cpu never looks at GPUs


def test_auto_falls_back_with_one_line_and_gpu_fails_with_one_line():
    choice = devices.choose("auto", NO_GPU)
    assert choice.kind == "cpu" and "\n" not in choice.note
    assert choice.note == ("render.device = auto: no GPU found (OPTIX, CUDA, HIP, ONEAPI: no device; METAL: not "
                           "built into this Blender); rendering on the CPU")
    with pytest.raises(devices.DeviceError) as err:
        devices.choose("gpu", {})
    assert "\n" not in str(err.value)
    assert str(err.value).startswith("render.device = gpu: no GPU found (OPTIX, CUDA, HIP, ONEAPI, METAL: not built")


def test_bad_values_name_the_key():
    with pytest.raises(ConfigError, match=r"manifest.json: 'render.device' must be one of cpu, gpu, auto, got 'GPU0'"):
        devices.check_kind("GPU0", "manifest.json")
    with pytest.raises(ConfigError, match="PARCEL3D_DEVICE"):
        devices.pin_from_env({devices.ENV_DEVICE: "fast"})
    with pytest.raises(ConfigError, match="PARCEL3D_GPU_INDEX"):
        devices.pin_from_env({devices.ENV_DEVICE: "gpu", devices.ENV_BACKEND: "CUDA", devices.ENV_INDEX: "-1"})
    with pytest.raises(ConfigError, match="PARCEL3D_GPU_BACKEND"):
        devices.pin_from_env({devices.ENV_DEVICE: "gpu", devices.ENV_BACKEND: "OPENCL"})


def test_manifest_key_defaults_to_cpu_and_is_checked(tmp_path):
    from parcel3d.core.config.manifest import load_recipe

    assert load_recipe(None).render.device == "cpu"
    assert load_recipe(None, ["render.device=auto"]).render.device == "auto"
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"render": {"device": "cuda"}}))
    with pytest.raises(ConfigError, match=r"m.json: 'render.device' must be one of cpu, gpu, auto, got 'cuda'"):
        load_recipe(path)


def test_one_worker_per_gpu_each_pinned_to_its_own_device():
    choice = devices.choose("gpu", TWO_NVIDIA)
    envs = devices.worker_envs(choice, None, cpu_workers=7)
    assert [(e[devices.ENV_BACKEND], e[devices.ENV_INDEX], e[devices.ENV_ID]) for e in envs] == [
        ("OPTIX", "0", "CUDA_RTX_0000:01:00_OptiX"), ("OPTIX", "1", "CUDA_RTX_0000:02:00_OptiX")]
    # more workers than GPUs: round robin; CPU runs are unpinned and use the CPU default count
    assert [e[devices.ENV_INDEX] for e in devices.worker_envs(choice, 3)] == ["0", "1", "0"]
    assert devices.worker_envs(devices.choose("auto", NO_GPU), None, cpu_workers=2) == [{"PARCEL3D_DEVICE": "cpu"}] * 2
    with pytest.raises(ConfigError, match="--workers"):
        devices.worker_envs(choice, 0)


def test_a_worker_switches_on_exactly_its_pinned_device():
    env = devices.worker_envs(devices.choose("gpu", TWO_NVIDIA), None)[1]
    pin = devices.pin_from_env(env)
    choice, device = devices.resolve_pin(pin, TWO_NVIDIA)
    assert device == {"id": "CUDA_RTX_0000:02:00_OptiX", "name": "NVIDIA RTX A6000"} and choice.backend == "OPTIX"
    # Cycles' device list holds every backend's entries and the CPU; only the pinned one is used
    entries = [{"type": "CUDA", "id": "CUDA_RTX_0000:01:00"}, {"type": "CUDA", "id": "CUDA_RTX_0000:02:00"},
               {"type": "OPTIX", "id": "CUDA_RTX_0000:01:00_OptiX"}, {"type": "OPTIX", "id": "CUDA_RTX_0000:02:00_OptiX"},
               {"type": "CPU", "id": "CPU"}]
    assert devices.use_flags(entries, choice.backend, device["id"]) == [False, False, False, True, False]
    assert devices.use_flags(entries, None, None) == [False] * 5
    # the record names the kind and model, never the index: same bytes whichever worker rendered the scene
    first = devices.resolve_pin(devices.pin_from_env(devices.worker_envs(choice, None)[0]), TWO_NVIDIA)
    assert devices.record(*first) == devices.record(choice, device) == \
        {"kind": "gpu", "backend": "OPTIX", "name": "NVIDIA RTX A6000"}
    assert devices.describe(devices.record(choice, device)) == "GPU (OPTIX: NVIDIA RTX A6000)"
    assert devices.record(devices.Choice("cpu")) == {"kind": "cpu"} and devices.describe({"kind": "cpu"}) == "CPU"


def test_a_pin_that_no_longer_matches_is_an_error():
    pin = devices.Pin("gpu", "OPTIX", 1, "CUDA_RTX_0000:02:00_OptiX")
    one_left = {"OPTIX": TWO_NVIDIA["OPTIX"][:1]}
    with pytest.raises(devices.DeviceError, match="is not among this worker's devices"):
        devices.resolve_pin(pin, one_left)
    with pytest.raises(devices.DeviceError, match="index 1 is out of range"):
        devices.resolve_pin(devices.Pin("gpu", "OPTIX", 1), one_left)
    with pytest.raises(devices.DeviceError, match="sees no OPTIX device"):
        devices.resolve_pin(pin, NO_GPU)
    # an unpinned worker (started by hand) resolves the request itself
    assert devices.resolve_pin(devices.Pin("auto"), NO_GPU)[0].kind == "cpu"


# --- on this machine (no GPU): the bpy side and the farm's one-line behaviour ---------------------------------


@pytest.mark.blender
def test_blender_probe_lists_backends_and_a_gpu_pin_fails_in_one_line(blender):
    from parcel3d.bl import devices as bl_devices

    found = bl_devices.probe()
    assert set(found) <= set(devices.BACKENDS) and all(v == [] for v in found.values())  # no GPU here
    scene = blender.context.scene
    scene.render.engine = "CYCLES"
    bl_devices.configure(devices.Pin("auto"))
    assert bl_devices.apply(scene) == {"kind": "cpu"} and scene.cycles.device == "CPU"
    bl_devices.configure(devices.Pin("gpu", "CUDA", 0, "CUDA_missing"))
    with pytest.raises(devices.DeviceError, match="this worker sees no CUDA device"):
        bl_devices.apply(scene)
    bl_devices.configure(devices.Pin("cpu"))


@pytest.mark.blender
def test_farm_render_auto_says_so_once_and_gpu_is_a_one_line_error(planned, specs, tmp_path):
    pytest.importorskip("bpy")
    from conftest import copy_release
    from farm.stages.plan import write_specs

    out = copy_release(planned, tmp_path / "rel")
    write_specs([specs[0]], out / "specs" / "scenes.jsonl")
    manifest = json.loads((out / "specs" / "manifest.json").read_text())
    manifest["render"]["device"] = "gpu"  # the plan's choice
    (out / "specs" / "manifest.json").write_text(json.dumps(manifest))
    env_cmd = [sys.executable, "-m", "farm", "render", "--out", str(out)]
    failed = subprocess.run(env_cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert failed.returncode == 1
    assert failed.stderr.strip().splitlines() == [
        "error: render.device = gpu: no GPU found (OPTIX, CUDA, HIP, ONEAPI: no device; METAL: not built into this "
        "Blender); use render.device=auto to fall back to the CPU"]
    assert not (out / "scenes").exists()
    bad = subprocess.run(env_cmd + ["--set", "render.device=tpu"], cwd=REPO, capture_output=True, text=True)
    assert bad.returncode == 1 and bad.stderr.strip() == (
        "error: --set render.device: 'render.device' must be one of cpu, gpu, auto, got 'tpu'")
    auto = subprocess.run(env_cmd + ["--set", "render.device=auto"], cwd=REPO, capture_output=True, text=True,
                          timeout=600)
    assert auto.returncode == 0, auto.stderr
    said = [l for l in auto.stderr.splitlines() if "render.device" in l]
    assert said == ["render.device = auto: no GPU found (OPTIX, CUDA, HIP, ONEAPI: no device; METAL: not built into "
                    "this Blender); rendering on the CPU"]
    scene = out / "scenes" / specs[0]["split"] / specs[0]["scene_id"]
    record = json.loads((scene / "annotations.json").read_text())
    assert record["annotations"][0]["render_device"] == {"kind": "cpu"}
    assert json.loads((scene / "_complete.json").read_text())["device"] == {"kind": "cpu"}
