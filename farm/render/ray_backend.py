"""Ray backend: each actor holds one Blender session; scenes are tasks spread over the actors.

``python -m farm render --backend ray [--address ray://head:10001 | auto]`` runs on an existing
cluster; without ``--address`` a local Ray instance is started (what the tests do). Actors are
restarted by Ray when their process dies and the scene is retried (``max_task_retries``).
The code ships to every node with Ray's ``runtime_env`` (``working_dir`` = this repository, without
``out/`` and ``.venv``); every node needs the pinned packages (requirements.txt, e.g. one image) and
the release folder on a shared file system at the path the driver uses.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from ..paths import REPO_ROOT
from ..progress import bar
from .worker import print_summary, summarise


def _ray():
    try:
        import ray
    except ImportError:
        raise SystemExit("error: the ray backend needs Ray: pip install 'ray==2.60.0' (the 'ray' extra)") from None
    return ray


def run_ray(todo: list[tuple[str, str]], release: Path, workers: int, address: str | None = None,
            retries: int = 2, desc: str = "render (ray)", pre_failed: list[dict] = ()) -> dict:
    ray = _ray()
    release = Path(release).resolve()
    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    started_here = not ray.is_initialized()
    if started_here:
        passed = {k: os.environ[k] for k in ("PARCEL3D_VERIFY_OUTPUTS", "PARCEL3D_ENVMAP_CACHE_MIB") if k in os.environ}
        env = {"env_vars": {"PARCEL3D_THREADS": str(threads), "PARCEL3D_NO_PROGRESS": "1", **passed},
               "working_dir": str(REPO_ROOT),
               "excludes": ["/out/", "/.venv/", "/.git/", "/tests/", "__pycache__/", "*.pyc"]}
        kwargs = {"address": address} if address else {"num_cpus": max(workers, 1), "include_dashboard": False}
        ray.init(log_to_driver=False, runtime_env=env, **kwargs)

    @ray.remote(num_cpus=1, max_restarts=retries, max_task_retries=retries)
    class BlenderActor:
        """One Blender session per actor process, reused for every scene it gets."""

        def __init__(self, out: str):
            import farm  # noqa: F401  (puts blender_addon/ on sys.path)

            self.out = Path(out)

        def render(self, where: str, line: str) -> dict:
            from farm.render.worker import render_line

            return render_line(self.out, where, line)

    try:
        actors = [BlenderActor.remote(str(release)) for _ in range(max(1, workers))]
        pool = ray.util.ActorPool(actors)
        results = list(pre_failed)
        start = time.perf_counter()
        with bar(len(todo), desc, unit="scene") as progress:
            for answer in pool.map_unordered(lambda a, item: a.render.remote(*item), todo):
                results.append(answer)
                progress.update(1)
    finally:
        if started_here:
            ray.shutdown()
    summary = summarise(results, time.perf_counter() - start)
    summary["workers"] = workers
    print_summary(summary)
    return summary
