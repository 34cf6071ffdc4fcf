"""Run policy of the farm's commands: which shard, which render device and run-time render settings.

``render`` takes the recipe its release was planned with (``specs/manifest.json``): only the keys
that change how a run renders, never what it renders (:data:`RUN_TIME_KEYS`), may be overridden
with ``--set``. The rest is fixed by the plan, so every shard of a release renders the same specs.
"""

from __future__ import annotations

import os
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.config.manifest import load_resolved, parse_override
from parcel3d.core.config.recipe import Recipe, RenderSettings
from parcel3d.core.errors import ConfigError

#: Recipe keys a render run may set for itself: where and how it renders, not what.
RUN_TIME_KEYS = ("render.device", "render.envmap_cache_mib", "render.cores_per_worker")


def render_settings(release: Path, overrides: list[str]) -> RenderSettings:
    """The ``render`` section of a render run: the plan's recipe (else the defaults), with
    ``--set`` for :data:`RUN_TIME_KEYS` only."""
    planned = Path(release) / layout.RESOLVED_MANIFEST
    recipe = load_resolved(planned) if planned.is_file() else Recipe()
    changes = {}
    for item in overrides:
        key, value = parse_override(item)
        if key not in RUN_TIME_KEYS:
            raise ConfigError(None, f"--set {key}: render takes only {', '.join(RUN_TIME_KEYS)}; the other keys "
                                    "are fixed by the plan (set them on 'plan')")
        changes[key] = value
    if changes:  # checked as every recipe change is (render.device among cpu, gpu, auto)
        recipe = recipe.with_values(changes, source="--set " + ", ".join(changes))
    return recipe.render


def shard_from_env() -> int:
    """SHARD from a cluster scheduler: Slurm arrays, then Kubernetes indexed jobs; else 0."""
    for var in ("SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"):
        value = os.environ.get(var, "").strip()
        if value.isdigit():
            return int(value)
        if value:  # set but not an index: rendering shard 0 instead would duplicate another task's work
            raise ConfigError(var, f"is {value!r}, not a shard index (pass --shard to override)")
    return 0
