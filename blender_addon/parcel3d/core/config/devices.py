"""Render devices: which Cycles device a render runs on. Pure logic; ``bl/devices.py`` talks to Blender.

``render.device`` (manifest key, ``--set render.device=...``, add-on preference) is one of

- ``cpu``  (the default): Cycles on the CPU, the same pixels on every machine with the same Blender;
- ``gpu``: the first GPU backend that has a device, tried in the order :data:`BACKENDS`; no GPU is an error;
- ``auto``: like ``gpu``, but without a GPU the render falls back to the CPU and says why, once.

The farm resolves the request once per run from a probe of the Blender that renders (a dict
``backend -> [{"id", "name"}, ...]``; a backend missing from the dict is not built into that
Blender), then starts one worker per GPU, each pinned to its own device through the environment
(:data:`ENV_DEVICE`, :data:`ENV_BACKEND`, :data:`ENV_INDEX`, :data:`ENV_ID`). Inside the worker, exactly
the pinned device is switched on, and the CPU is off (no hybrid rendering), so a scene's pixels
depend on the device kind and model only, never on which worker rendered it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from ..errors import ConfigError

KINDS = ("cpu", "gpu", "auto")
#: GPU backends (Cycles ``compute_device_type`` values), in the order they are tried.
BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")
KEY = "render.device"

ENV_DEVICE = "PARCEL3D_DEVICE"        # "cpu", "gpu" or "auto" (a worker started without a pin resolves it)
ENV_BACKEND = "PARCEL3D_GPU_BACKEND"  # e.g. "OPTIX"
ENV_INDEX = "PARCEL3D_GPU_INDEX"      # position of the worker's GPU among the backend's devices
ENV_ID = "PARCEL3D_GPU_ID"            # Cycles' persistent id of that device (checked against the index)


class DeviceError(ConfigError):
    """The requested render device cannot be used here."""


def check_kind(value, source: str | None = None, key: str = KEY) -> str:
    """``value`` if it is a valid ``render.device``, else a one-line error naming the key (and file)."""
    if value not in KINDS:
        raise ConfigError(source, f"{key!r} must be one of {', '.join(KINDS)}, got {value!r}")
    return value


@dataclass(frozen=True)
class Choice:
    """What a run renders on: ``kind`` "cpu" or "gpu"; for a GPU, the backend and its devices."""

    kind: str
    backend: str = "NONE"
    devices: tuple = ()
    note: str = ""  # one line when ``auto`` fell back to the CPU


def _why_no_gpu(available: Mapping[str, list]) -> str:
    empty = [b for b in BACKENDS if b in available]
    missing = [b for b in BACKENDS if b not in available]
    parts = ([f"{', '.join(empty)}: no device"] if empty else []) + \
            ([f"{', '.join(missing)}: not built into this Blender"] if missing else [])
    return "no GPU found (" + "; ".join(parts) + ")"


def choose(request: str, available: Mapping[str, list]) -> Choice:
    """Resolve ``request`` against a probe (``backend -> devices``); first backend of :data:`BACKENDS` wins."""
    check_kind(request)
    if request == "cpu":
        return Choice("cpu")
    for backend in BACKENDS:
        devices = [d for d in available.get(backend) or () if d.get("id")]
        if devices:
            return Choice("gpu", backend, tuple({"id": str(d["id"]), "name": str(d.get("name", ""))} for d in devices))
    why = _why_no_gpu(available)
    if request == "gpu":
        raise DeviceError(None, f"{KEY} = gpu: {why}; use {KEY}=auto to fall back to the CPU")
    return Choice("cpu", note=f"{KEY} = auto: {why}; rendering on the CPU")


def worker_envs(choice: Choice, workers: int | None, cpu_workers: int = 1) -> list[dict]:
    """The environment of each render worker.

    A GPU run gets one worker per GPU unless ``workers`` says otherwise; worker k is pinned to
    GPU k mod n. A CPU run gets ``workers`` (default ``cpu_workers``) unpinned CPU workers.
    """
    if workers is not None and workers < 1:
        raise ConfigError(None, f"--workers must be >= 1, got {workers}")
    if choice.kind == "cpu":
        return [{ENV_DEVICE: "cpu"} for _ in range(workers or max(1, cpu_workers))]
    n = len(choice.devices)
    return [{ENV_DEVICE: "gpu", ENV_BACKEND: choice.backend, ENV_INDEX: str(k % n), ENV_ID: choice.devices[k % n]["id"]}
            for k in range(workers or n)]


@dataclass(frozen=True)
class Pin:
    """A worker's device: ``kind`` "cpu", "gpu" or "auto"; a GPU pin names backend, index and id."""

    kind: str
    backend: str | None = None
    index: int = 0
    device_id: str | None = None


def pin_from_env(env: Mapping[str, str], default: str = "cpu") -> Pin:
    """The pin the pool put into a worker's environment (or ``default`` when there is none)."""
    kind = check_kind(env.get(ENV_DEVICE) or default, key=ENV_DEVICE)
    backend = env.get(ENV_BACKEND) or None
    if backend is not None and backend not in BACKENDS:
        raise ConfigError(None, f"{ENV_BACKEND} must be one of {', '.join(BACKENDS)}, got {backend!r}")
    raw = env.get(ENV_INDEX, "0") or "0"
    if not raw.isdigit():
        raise ConfigError(None, f"{ENV_INDEX} must be a device index >= 0, got {raw!r}")
    return Pin(kind, backend, int(raw), env.get(ENV_ID) or None)


def resolve_pin(pin: Pin, available: Mapping[str, list]) -> tuple[Choice, dict | None]:
    """(choice, the one GPU to use or None) for a worker, from its pin and its own probe."""
    if pin.kind != "gpu" or pin.backend is None:
        choice = choose(pin.kind, available)
        return choice, (choice.devices[pin.index % len(choice.devices)] if choice.kind == "gpu" else None)
    devices = [d for d in available.get(pin.backend) or () if d.get("id")]
    if not devices:
        raise DeviceError(None, f"{KEY} = gpu: this worker sees no {pin.backend} device")
    if pin.device_id is not None:
        match = [d for d in devices if str(d["id"]) == pin.device_id]
        if not match:
            raise DeviceError(None, f"{KEY} = gpu: {pin.backend} device {pin.device_id!r} (index {pin.index}) "
                                    f"is not among this worker's devices")
        device = match[0]
    elif pin.index < len(devices):
        device = devices[pin.index]
    else:
        raise DeviceError(None, f"{KEY} = gpu: {pin.backend} device index {pin.index} is out of range "
                                f"({len(devices)} devices)")
    device = {"id": str(device["id"]), "name": str(device.get("name", ""))}
    return Choice("gpu", pin.backend, (device,)), device


def use_flags(entries: list[Mapping], backend: str | None, device_id: str | None) -> list[bool]:
    """``use`` for each Cycles device entry (``type``, ``id``): only the pinned GPU is on, never the CPU."""
    return [backend is not None and e["type"] == backend and str(e["id"]) == device_id for e in entries]


def record(choice: Choice, device: dict | None = None) -> dict:
    """What a scene's record says about its device (no index: same bytes whichever worker rendered it)."""
    if choice.kind == "cpu":
        return {"kind": "cpu"}
    return {"kind": "gpu", "backend": choice.backend, "name": (device or choice.devices[0])["name"]}


def describe(rec: Mapping) -> str:
    """``CPU`` or ``GPU (OPTIX: NVIDIA RTX A6000)`` for a record."""
    if rec.get("kind") != "gpu":
        return "CPU"
    return f"GPU ({rec.get('backend')}: {rec.get('name') or 'unnamed device'})"
