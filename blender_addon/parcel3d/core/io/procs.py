"""Processes and hosts: who owns a lock or a temp folder, and whether it is still alive."""

from __future__ import annotations

import os
import socket


def host() -> str:
    return socket.gethostname().split(".")[0]


def pid_alive(pid: int) -> bool:
    """Whether a process of this host is running (Windows: without os.kill, which would kill it).

    A zombie is not running: a killed worker whose parent died too stays one where nothing reaps
    orphans (a container whose pid 1 is not an init), and its temp folders must still be cleared."""
    if pid <= 0:
        return False
    if os.name == "nt":
        import ctypes

        handle = ctypes.windll.kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        code = ctypes.c_ulong()
        ctypes.windll.kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        ctypes.windll.kernel32.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not _zombie(pid)


def _zombie(pid: int) -> bool:
    """Linux: the state field of ``/proc/<pid>/stat`` (after the parenthesised name) is ``Z``."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return False  # no procfs (macOS, BSD): os.kill's answer stands
    return stat[stat.rfind(b")") + 1:].split()[:1] == [b"Z"]
