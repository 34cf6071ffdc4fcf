"""Exclusive locks on a release folder (per stage, per shard), safe across processes and hosts.

A lock is a file created with ``O_EXCL`` holding the owner's host, pid and command. A second
run finds it and says who holds it (or waits with ``--wait``). A lock whose owner died on this
host is stale and taken over; one held on another host is honoured (its pid cannot be checked
from here) until it is removed or ``--force-unlock`` is given.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.layout import LOCKS
from parcel3d.core.io.procs import host, pid_alive


class LockError(Parcel3DError):
    """Another run holds the lock."""


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def lock_path(release: Path, name: str) -> Path:
    return Path(release) / LOCKS / f"{name}.lock"


@contextlib.contextmanager
def exclusive(release: Path, name: str, what: str, wait: bool = False, force: bool = False, poll_s: float = 2.0):
    """Hold ``OUT/logs/locks/<name>.lock`` for the duration of the block."""
    path = lock_path(release, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    me = {"host": host(), "pid": os.getpid(), "command": " ".join(sys.argv[:6]), "since": int(time.time())}
    announced = False
    while True:
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _read(path)
            stale = holder.get("host") == me["host"] and not pid_alive(int(holder.get("pid", -1)))
            if stale or force or not holder:
                path.unlink(missing_ok=True)  # the owner died (or asked to): take over
                continue
            if not wait:
                since = time.strftime("%Y-%m-%d %H:%M", time.localtime(holder.get("since", 0)))
                raise LockError(path, f"{what} is already running (pid {holder.get('pid')} on {holder.get('host')} "
                                      f"since {since}); wait for it, pass --wait, or --force-unlock if it is gone")
            if not announced:
                print(f"waiting for {what} (pid {holder.get('pid')} on {holder.get('host')}) ...", file=sys.stderr)
                announced = True
            time.sleep(poll_s)
            continue
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        break
    try:
        yield path
    finally:
        if _read(path).get("pid") == me["pid"] and _read(path).get("host") == me["host"]:
            path.unlink(missing_ok=True)


def held_by_other(release: Path, name: str) -> dict | None:
    """The live holder of a lock, if another process holds it."""
    path = lock_path(release, name)
    holder = _read(path) if path.is_file() else {}
    if not holder or (holder.get("host") == host() and not pid_alive(int(holder.get("pid", -1)))):
        return None
    if holder.get("host") == host() and holder.get("pid") == os.getpid():
        return None
    return holder


def live_holders(release: Path, prefix: str) -> list[tuple[str, dict]]:
    """(lock name, holder) of every lock ``<prefix>*`` another live process holds."""
    folder = Path(release) / LOCKS
    names = sorted(p.stem for p in folder.glob(f"{prefix}*.lock")) if folder.is_dir() else []
    return [(n, h) for n in names if (h := held_by_other(release, n)) is not None]
