"""One interface over the render backends: the same arguments, failure records and summary.

``local`` (:mod:`farm.render.pool`): W persistent processes on this machine. ``ray``
(:mod:`farm.render.ray_backend`): actors on a Ray cluster. Both take ``todo`` [(where, spec line)],
retry a scene whose worker died ``retries`` times and then record it as failed (never drop it),
count ``pre_failed`` (lines refused before rendering) in the summary, honour Ctrl-C after the scenes
in hand, and resolve ``render.device`` with the same rules (one worker per GPU, ``auto`` falls back to
the CPU with one line, ``gpu`` without a GPU is a one-line error).
"""

from __future__ import annotations

from pathlib import Path

from parcel3d.core.config.recipe import RenderSettings
from parcel3d.core.errors import ConfigError

BACKENDS = ("local", "ray")


def run_backend(backend: str, todo: list[tuple[str, str]], release: Path, *, workers: int | None = None,
                retries: int = 2, desc: str = "render", device: str = "cpu", pre_failed: list[dict] = (),
                cores_per_worker: int = RenderSettings().cores_per_worker, blender: str | None = None,
                address: str | None = None) -> dict:
    """Render ``todo`` with ``backend``; returns the summary (``rendered``, ``skipped``, ``failed``, ...)."""
    if backend not in BACKENDS:
        raise ConfigError(None, f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        if blender:
            raise ConfigError(None, "--blender runs local workers in a Blender binary; Ray actors use the bpy wheel")
        from .ray_backend import run_ray

        return run_ray(todo, release, workers, address, retries, desc, pre_failed=list(pre_failed), device=device,
                       cores_per_worker=cores_per_worker)
    if address:
        raise ConfigError(None, "--address is a Ray cluster's address: use it with --backend ray")
    from .pool import run_local

    return run_local(todo, release, workers, retries, desc, blender, device, pre_failed=list(pre_failed),
                     cores_per_worker=cores_per_worker)
