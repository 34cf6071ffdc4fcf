"""Progress bars and parallel maps shared by the farm's commands."""

from __future__ import annotations

import os
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable

from tqdm import tqdm

# No tqdm monitor thread: the farm forks worker pools, and forking a multi-threaded process is unsafe
# (Python 3.12+ warns about it).
tqdm.monitor_interval = 0


# Ctrl-C (or a cancelled GUI job) stops the farm between items, never inside one: the first SIGINT
# only asks to stop, and the next progress step in the main thread raises KeyboardInterrupt. (A
# KeyboardInterrupt raised at the signal itself would often land inside Blender's Python callbacks
# -- Cycles' render and bake are Python -- where Blender prints and swallows it, and the item runs
# on.) A second SIGINT interrupts at once.
_STOP = threading.Event()


def _on_sigint(signum, frame):
    if _STOP.is_set():
        raise KeyboardInterrupt
    _STOP.set()
    print("\nstopping after the current item (Ctrl-C again to stop now)", file=sys.stderr, flush=True)


def install_stop_handler() -> None:
    """Route SIGINT to the stop request (call from the main thread of a farm process)."""
    signal.signal(signal.SIGINT, _on_sigint)


def stop_requested() -> bool:
    return _STOP.is_set()


def check_stop() -> None:
    """Raise KeyboardInterrupt when a stop was asked for (between items, in the main thread)."""
    if _STOP.is_set() and threading.current_thread() is threading.main_thread():
        raise KeyboardInterrupt


class _Bar(tqdm):
    checks_stop = True

    def update(self, n=1):
        shown = super().update(n)
        if self.checks_stop:
            check_stop()
        return shown


def bar(total: int, desc: str, unit: str = "model", checks_stop: bool = True):
    """A tqdm bar on stderr; redraws sparsely when stderr is a log file rather than a terminal.

    Each step is also where a requested stop (:func:`check_stop`) takes effect, unless ``checks_stop``
    is false (a loop that drains the work in hand itself and then stops, as the Ray driver does).
    """
    progress = _Bar(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                    mininterval=_redraw_interval(), disable=os.environ.get("PARCEL3D_NO_PROGRESS") == "1")
    progress.checks_stop = checks_stop
    return progress


def _redraw_interval() -> float:
    """Seconds between redraws: 0.2 on a terminal, 5 into a log file, unless ``PARCEL3D_PROGRESS_INTERVAL``
    says otherwise (the add-on's jobs read their progress from the log, and ask for 0.5)."""
    try:
        return max(0.05, float(os.environ["PARCEL3D_PROGRESS_INTERVAL"]))
    except (KeyError, ValueError):
        return 0.2 if sys.stderr.isatty() else 5.0


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def default_render_workers(cores_per_worker: int) -> int:
    """One Blender worker per ``cores_per_worker`` cores (the recipe's ``render.cores_per_worker``):
    Cycles uses the threads; more workers only add memory."""
    return max(1, (os.cpu_count() or 1) // max(1, int(cores_per_worker)))


def _die_with_parent() -> None:
    """Worker initializer: on Linux, a worker ends when the farm process does (a killed or crashed
    parent must not leave Blender workers waiting forever)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def parallel_map(fn: Callable, items: Iterable, *, workers: int, desc: str, unit: str = "model",
                 chunksize: int = 1):
    """Yield ``(item, result, error)`` for each item, in completion order, with a progress bar.

    ``fn`` runs in worker processes (or inline when ``workers == 1``, and always inside a process
    that has imported bpy: forking Blender is unsafe); an exception from one item is returned as
    its error and never stops the batch.
    """
    items = list(items)
    with bar(len(items), desc, unit) as progress:
        if workers <= 1 or len(items) <= 1 or "bpy" in sys.modules:
            for item in items:
                try:
                    yield item, fn(item), None
                except Exception as exc:  # isolate per-item failures
                    yield item, None, exc
                progress.update(1)
            return
        orphans = []  # items whose worker process died (segfault, OOM kill): retried in isolation
        with ProcessPoolExecutor(max_workers=workers, initializer=_die_with_parent) as pool:
            futures = {pool.submit(fn, item): item for item in items}
            try:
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
            except KeyboardInterrupt:  # stop: let running items finish, drop the queued ones
                pool.shutdown(wait=True, cancel_futures=True)
                raise
        for item in orphans:
            with ProcessPoolExecutor(max_workers=1, initializer=_die_with_parent) as solo:
                try:
                    yield item, solo.submit(fn, item).result(), None
                except BrokenProcessPool:
                    yield item, None, WorkerCrash(f"worker process died while processing {item}")
                except Exception as exc:
                    yield item, None, exc
            progress.update(1)


def _call_indexed(fn: Callable, pair: tuple):
    return fn(pair[1])


#: Below this many items a process pool costs more than it saves (each worker imports numpy, trimesh, ...).
MIN_PARALLEL_ITEMS = 48


def ordered_mapper(workers: int, desc: str, unit: str = "record", on_error: Callable | None = None,
                   min_parallel: int = MIN_PARALLEL_ITEMS) -> Callable:
    """A ``map`` for core functions that take one (``validate_release(..., mapper=...)``): ``fn`` over the
    items in ``workers`` processes (in this one below ``min_parallel`` items) with a progress bar, the
    results in the items' order. An item whose ``fn`` raised or whose worker died gives
    ``on_error(item, error)`` (without one, it is raised)."""
    import functools

    def mapper(fn: Callable, items: Iterable) -> list:
        pairs = list(enumerate(items))
        results = [None] * len(pairs)
        pool = workers if len(pairs) >= min_parallel else 1
        for (k, item), result, error in parallel_map(functools.partial(_call_indexed, fn), pairs,
                                                     workers=min(pool, max(1, len(pairs))), desc=desc, unit=unit):
            if error is not None:
                if on_error is None:
                    raise WorkerCrash(f"{desc}: item {k}: {error}") from error
                result = on_error(item, error)
            results[k] = result
        return results

    return mapper


class WorkerCrash(RuntimeError):
    """A worker process was killed (signal, out of memory) while handling one item."""
