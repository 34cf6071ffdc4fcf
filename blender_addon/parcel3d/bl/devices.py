"""Cycles render devices through Blender's documented preferences API (the rules are in core/config/devices.py).

``bpy.context.preferences.addons["cycles"].preferences``: ``compute_device_type`` (an enum whose items
are the backends built into this Blender: assigning another raises TypeError), ``refresh_devices()``
(``get_devices()`` in older Blenders) to fill ``devices``, ``devices[i].use``; then
``scene.cycles.device = "GPU"``. Factory resets (the farm resets the session before every scene)
also reset these preferences, so :func:`apply` sets them again for every scene it builds.
"""

from __future__ import annotations

import os
import sys

import bpy

from ..core.config import devices as core

_STATE: dict = {"pin": None, "record": {"kind": "cpu"}, "noted": False}


def _cycles_preferences():
    addon = bpy.context.preferences.addons.get("cycles")
    if addon is None or addon.preferences is None:
        raise core.DeviceError(None, "the Cycles add-on is not enabled in this Blender: no render devices")
    return addon.preferences


def _refresh(prefs) -> None:
    if hasattr(prefs, "refresh_devices"):
        prefs.refresh_devices()
    else:  # older API: get_devices() refreshes as a side effect
        prefs.get_devices()


def probe() -> dict[str, list[dict]]:
    """``backend -> [{"id", "name"}]`` for each GPU backend built into this Blender (empty: no device)."""
    prefs = _cycles_preferences()
    built = []
    previous = prefs.compute_device_type
    try:
        for backend in core.BACKENDS:
            try:
                prefs.compute_device_type = backend
            except TypeError:  # not an item of the enum: this Blender was built without it
                continue
            built.append(backend)
        _refresh(prefs)
    finally:
        prefs.compute_device_type = previous
    return {b: [{"id": d.id, "name": d.name} for d in prefs.devices if d.type == b] for b in built}


def configure(pin: core.Pin | None = None) -> core.Pin:
    """The device this process renders on (default: the pin in the environment); checked now, not mid-run."""
    pin = pin if pin is not None else core.pin_from_env(os.environ)
    _STATE["pin"], _STATE["noted"] = pin, False
    return pin


def configure_request(kind: str) -> str:
    """Configure this process (the GUI) for ``render.device = kind`` on the first GPU found; returns the
    one line of an ``auto`` fallback ('' otherwise). ``gpu`` without a GPU raises :class:`DeviceError`."""
    core.check_kind(kind, key="the Render Device preference")
    if kind == "cpu":
        configure(core.Pin("cpu"))
        return ""
    choice = core.choose(kind, probe())
    if choice.kind == "cpu":
        configure(core.Pin("cpu"))
        return choice.note
    configure(core.Pin("gpu", choice.backend, 0, choice.devices[0]["id"]))
    return ""


def apply(scene: bpy.types.Scene) -> dict:
    """Put ``scene`` on the configured device; returns the record of the device used."""
    pin = _STATE["pin"] if _STATE["pin"] is not None else configure()
    if pin.kind == "cpu":
        scene.cycles.device = "CPU"
        _STATE["record"] = {"kind": "cpu"}
        return _STATE["record"]
    choice, device = core.resolve_pin(pin, probe())
    if choice.kind == "cpu":
        if choice.note and not _STATE["noted"]:
            print(choice.note, file=sys.stderr)
            _STATE["noted"] = True
        scene.cycles.device = "CPU"
    else:
        prefs = _cycles_preferences()
        prefs.compute_device_type = choice.backend
        _refresh(prefs)
        entries = [{"type": d.type, "id": d.id} for d in prefs.devices]
        for entry, use in zip(prefs.devices, core.use_flags(entries, choice.backend, device["id"])):
            entry.use = use
        scene.cycles.device = "GPU"
    _STATE["record"] = core.record(choice, device)
    return _STATE["record"]


def current() -> dict:
    """The record of the device of the last scene :func:`apply` set up."""
    return dict(_STATE["record"])
