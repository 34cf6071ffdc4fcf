"""Progress bars and parallel maps shared by the farm's commands."""

from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable

from tqdm import tqdm

# No tqdm monitor thread: the farm forks worker pools, and forking a multi-threaded process is unsafe
# (Python 3.12+ warns about it).
tqdm.monitor_interval = 0


def bar(total: int, desc: str, unit: str = "model"):
    """A tqdm bar on stderr; redraws sparsely when stderr is a log file rather than a terminal."""
    tty = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                mininterval=0.2 if tty else 5.0, disable=os.environ.get("PARCEL3D_NO_PROGRESS") == "1")


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def default_render_workers() -> int:
    """One Blender worker per 8 cores: Cycles uses the threads; more workers only add memory."""
    return max(1, (os.cpu_count() or 1) // 8)


def parallel_map(fn: Callable, items: Iterable, *, workers: int, desc: str, unit: str = "model",
                 chunksize: int = 1):
    """Yield ``(item, result, error)`` for each item, in completion order, with a progress bar.

    ``fn`` runs in worker processes (or inline when ``workers == 1``); an exception from one
    item is returned as its error and never stops the batch.
    """
    items = list(items)
    with bar(len(items), desc, unit) as progress:
        if workers <= 1 or len(items) <= 1:
            for item in items:
                try:
                    yield item, fn(item), None
                except Exception as exc:  # isolate per-item failures
                    yield item, None, exc
                progress.update(1)
            return
        orphans = []  # items whose worker process died (segfault, OOM kill): retried in isolation
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(fn, item): item for item in items}
            for fut in as_completed(futures):
                item = futures[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    orphans.append(item)
                    continue
                except Exception as exc:
                    yield item, None, exc
                else:
                    yield item, result, None
                progress.update(1)
        for item in orphans:
            with ProcessPoolExecutor(max_workers=1) as solo:
                try:
                    yield item, solo.submit(fn, item).result(), None
                except BrokenProcessPool:
                    yield item, None, WorkerCrash(f"worker process died while processing {item}")
                except Exception as exc:
                    yield item, None, exc
            progress.update(1)


class WorkerCrash(RuntimeError):
    """A worker process was killed (signal, out of memory) while handling one item."""
