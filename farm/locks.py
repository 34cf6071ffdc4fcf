"""Exclusive locks on a release folder (per stage, per shard), safe across processes and hosts.

A lock is a file ``OUT/logs/locks/<name>.lock`` created with ``O_EXCL`` holding the owner's host,
pid, command and start time. A second run finds it and says who holds it (or waits with
``--wait``). A lock whose owner died on this host is stale and taken over; one held on another
host is honoured (its pid cannot be checked from here) until it is removed or ``--force-unlock``
is given.

Creating, judging and taking over a lock, and releasing it, happen while holding a short-lived
OS lock on a guard file ``<name>.lock.flock`` beside it (``fcntl.flock``; ``msvcrt.locking`` on
Windows) that is never deleted. So a process that read a lock as stale cannot remove a fresh one
another process created meanwhile: reading and replacing are one step for every process of a
host (and of every host whose shared file system honours the OS lock; where the file system
refuses it the guard is skipped and only ``O_EXCL`` protects creation). The kernel drops the
guard when its holder dies, so a killed run never leaves it held.

A lock file that is not a lock (a folder, a FIFO, not UTF-8, not a JSON object with a host, a
positive integer pid and an integer ``since``, empty) is never taken for free: it is an error
naming the file, left as it is (``--force-unlock`` replaces a malformed regular file).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import sys
import time
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.layout import LOCKS
from parcel3d.core.io.procs import host, pid_alive

try:  # POSIX
    import fcntl
except ImportError:  # Windows
    fcntl = None
try:
    import msvcrt
except ImportError:
    msvcrt = None

#: A lock file is a few hundred bytes; anything much bigger is not one (and is not read whole).
MAX_LOCK_BYTES = 64 * 1024
_PID_MAX = 2**31 - 1
_ADVICE = "remove it if no run is using it, or pass --force-unlock"


class LockError(Parcel3DError):
    """Another run holds the lock, or the lock file is not a lock."""


# --------------------------------------------------------------------------------------------
# the guard: a short OS lock around every read-judge-replace of one lock file


def _guard_path(path: Path) -> Path:
    return path.with_name(path.name + ".flock")


@contextlib.contextmanager
def _guard(path: Path):
    """Hold the OS lock on ``<lock>.flock`` (blocking) for the block; never deletes the file."""
    gpath = _guard_path(path)
    try:
        fd = os.open(gpath, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:
        try:
            fd = os.open(gpath, os.O_RDONLY)  # made by another user: a read-only fd can be locked too
        except OSError as exc:
            raise LockError(gpath, f"cannot open the lock guard file: {exc.strerror or exc}") from None
    except OSError as exc:
        raise LockError(gpath, f"cannot open the lock guard file: {exc.strerror or exc}") from None
    try:
        locked = _os_lock(fd, gpath)
        try:
            yield
        finally:
            if locked:
                _os_unlock(fd)
    finally:
        os.close(fd)


def _os_lock(fd: int, gpath: Path) -> bool:
    """Take the OS lock on ``fd``; False when the file system does not support it (no guard)."""
    if fcntl is not None:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
                return True
            except InterruptedError:
                continue
            except OSError as exc:
                if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL, errno.ENOSYS):
                    return False
                raise LockError(gpath, f"cannot lock the lock guard file: {exc.strerror or exc}") from None
    if msvcrt is not None:
        while True:
            try:
                os.lseek(fd, 0, os.SEEK_SET)
                msvcrt.locking(fd, msvcrt.LK_LOCK, 1)  # retries for ~10 s, then raises: retry again
                return True
            except OSError as exc:
                if exc.errno in (errno.EDEADLK, errno.EACCES):
                    continue
                return False
    return False


def _os_unlock(fd: int) -> None:
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
    elif msvcrt is not None:
        os.lseek(fd, 0, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)


# --------------------------------------------------------------------------------------------
# reading a lock file


class _Malformed(Exception):
    """The lock file is not a lock; ``regular`` says whether it is a plain file (--force-unlock may replace it)."""

    def __init__(self, problem: str, regular: bool):
        super().__init__(problem)
        self.problem, self.regular = problem, regular


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def _load(path: Path) -> tuple[dict, tuple[int, int]] | None:
    """The holder a lock file names and its (device, inode); None if there is no lock file.

    Raises ``_Malformed`` for anything that is not a lock this module wrote, and ``LockError`` when
    the file cannot be read. Never blocks (a FIFO is recognised before it is opened for reading)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise LockError(path, f"cannot read the lock file: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _Malformed(f"the lock file is {_kind(st.st_mode)}, not a lock file; remove it", regular=False)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise LockError(path, f"cannot read the lock file: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # replaced between lstat and open
            raise _Malformed(f"the lock file is {_kind(st.st_mode)}, not a lock file; remove it", regular=False)
        if st.st_size > MAX_LOCK_BYTES:
            raise _Malformed(f"the lock file is {st.st_size} bytes, too large to be a lock; {_ADVICE}", True)
        chunks, size = [], 0
        while size <= MAX_LOCK_BYTES:
            chunk = os.read(fd, MAX_LOCK_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise LockError(path, f"cannot read the lock file: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > MAX_LOCK_BYTES:
        raise _Malformed(f"the lock file is too large to be a lock; {_ADVICE}", True)
    return _parse(data), (st.st_dev, st.st_ino)


def _parse(data: bytes) -> dict:
    if not data.strip():
        raise _Malformed(f"the lock file is empty (a run killed while taking it?); {_ADVICE}", True)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _Malformed(f"the lock file is not UTF-8 text (byte {exc.start}); {_ADVICE}", True) from None
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise _Malformed(f"the lock file is not JSON ({getattr(exc, 'msg', exc)}); {_ADVICE}", True) from None
    if not isinstance(doc, dict):
        raise _Malformed(f"the lock file holds a JSON {type(doc).__name__}, not an object with host, pid and since; "
                         f"{_ADVICE}", True)
    h, pid, since = doc.get("host"), doc.get("pid"), doc.get("since")
    if not isinstance(h, str) or not h.strip():
        raise _Malformed(f"the lock file has no host name (host = {h!r}); {_ADVICE}", True)
    if not isinstance(pid, int) or isinstance(pid, bool) or not 0 < pid <= _PID_MAX:
        raise _Malformed(f"the lock file's pid {pid!r} is not a positive integer process id; {_ADVICE}", True)
    if not isinstance(since, int) or isinstance(since, bool) or since < 0:
        raise _Malformed(f"the lock file's since {since!r} is not an integer time (seconds since 1970); "
                         f"{_ADVICE}", True)
    return doc


def _read(path: Path) -> dict:
    """The holder a lock file names, {} if there is none; raises ``LockError`` if it is not a lock."""
    try:
        got = _load(path)
    except _Malformed as exc:
        raise LockError(path, exc.problem) from None
    return got[0] if got else {}


def _stale(holder: dict) -> bool:
    """The holder is a process of this host that is gone."""
    return holder.get("host") == host() and not pid_alive(holder["pid"])


def _mine(holder: dict) -> bool:
    return holder.get("host") == host() and holder.get("pid") == os.getpid()


def _when(since: int) -> str:
    try:
        return time.strftime("%Y-%m-%d %H:%M", time.localtime(since))
    except (OverflowError, OSError, ValueError):
        return f"{since} s after 1970"


# --------------------------------------------------------------------------------------------
# public API


def lock_path(release: Path, name: str) -> Path:
    return Path(release) / LOCKS / f"{name}.lock"


def _create(path: Path, me: dict) -> tuple[int, int] | None:
    """Create the lock file with ``O_EXCL`` and write ``me`` into it; its (device, inode), or None if it exists."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY | getattr(os, "O_BINARY", 0), 0o644)
    except FileExistsError:
        return None
    except OSError as exc:
        raise LockError(path, f"cannot create the lock file: {exc.strerror or exc}") from None
    try:
        try:
            os.write(fd, json.dumps(me).encode("utf-8"))
            st = os.fstat(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(path)  # ours: created by this O_EXCL open, under the guard
        raise LockError(path, f"cannot write the lock file: {exc.strerror or exc}") from None
    return st.st_dev, st.st_ino


def _try_take(path: Path, me: dict, force: bool) -> tuple[tuple[int, int] | None, dict]:
    """One guarded attempt: ((device, inode) of our new lock, {}) or (None, the live holder)."""
    with _guard(path):
        for _ in range(3):  # a lock released between our create and read: create again
            ident = _create(path, me)
            if ident is not None:
                return ident, {}
            try:
                got = _load(path)
            except _Malformed as exc:
                if not (force and exc.regular):
                    raise LockError(path, exc.problem) from None
                got = ({}, None)  # --force-unlock: the user says this malformed file is no lock
            if got is None:
                continue
            holder = got[0]
            if holder and not force and not _stale(holder):
                return None, holder
            # stale (its owner died on this host) or forced: replace it. Under the guard nobody else
            # can have replaced what we just read, so this unlinks exactly the lock we judged.
            try:
                os.unlink(path)
            except FileNotFoundError:
                pass
            except OSError as exc:
                raise LockError(path, f"cannot remove the stale lock file: {exc.strerror or exc}") from None
        raise LockError(path, "the lock file keeps appearing and vanishing; is something else managing it?")


@contextlib.contextmanager
def exclusive(release: Path, name: str, what: str, wait: bool = False, force: bool = False, poll_s: float = 2.0):
    """Hold ``OUT/logs/locks/<name>.lock`` for the duration of the block."""
    path = lock_path(release, name)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LockError(path.parent, f"cannot create the locks folder: {exc.strerror or exc}") from None
    me = {"host": host(), "pid": os.getpid(), "command": " ".join(sys.argv[:6]), "since": int(time.time())}
    announced = False
    while True:
        ident, holder = _try_take(path, me, force)
        if ident is not None:
            break
        busy = (f"{what} is already running (pid {holder.get('pid')} on {holder.get('host')} "
                f"since {_when(holder['since'])})")
        if not wait:
            raise LockError(path, f"{busy}; wait for it, pass --wait, or --force-unlock if it is gone")
        if _mine(holder):  # waiting for ourselves would never end
            raise LockError(path, f"{busy}: this very process holds it already")
        if not announced:
            print(f"waiting for {what} (pid {holder.get('pid')} on {holder.get('host')}) ...", file=sys.stderr)
            announced = True
        time.sleep(poll_s)
    try:
        yield path
    finally:
        _release(path, ident, me)


def _release(path: Path, ident: tuple[int, int], me: dict) -> None:
    """Remove our lock file, only if it still is the one we created (not replaced by --force-unlock)."""
    with contextlib.suppress(OSError, LockError):
        with _guard(path):
            try:
                got = _load(path)
            except _Malformed:
                return
            if got and got[1] == ident and got[0].get("pid") == me["pid"] and got[0].get("host") == me["host"]:
                os.unlink(path)


def held_by_other(release: Path, name: str) -> dict | None:
    """The live holder of a lock, if another process holds it (``LockError`` if the lock file is not a lock)."""
    path = lock_path(release, name)
    if not os.path.lexists(path):
        return None
    try:
        with _guard(path):
            holder = _read(path)
    except LockError as exc:
        if exc.path != os.fspath(_guard_path(path)):
            raise
        holder = _read(path)  # the guard cannot be made (read-only folder): read without it
    if not holder or _stale(holder) or _mine(holder):
        return None
    return holder


def live_holders(release: Path, prefix: str) -> list[tuple[str, dict]]:
    """(lock name, holder) of every lock ``<prefix>*`` another live process holds."""
    folder = Path(release) / LOCKS
    names = sorted(p.stem for p in folder.glob(f"{prefix}*.lock")) if folder.is_dir() else []
    return [(n, h) for n in names if (h := held_by_other(release, n)) is not None]
