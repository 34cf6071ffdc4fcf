"""farm.locks: malformed lock files are one-line errors, and taking over a stale lock is race-free."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path

import pytest

from farm.locks import LockError, exclusive, held_by_other, live_holders, lock_path
from parcel3d.core.io.procs import host, pid_alive

REPO = Path(__file__).resolve().parent.parent
DEAD_PID = 2**22 + 12345  # above Linux's largest pid_max: no process has it


def _json(doc) -> bytes:
    return json.dumps(doc).encode()


def _plant(path: Path, kind: str, payload) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "dir":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    else:
        path.write_bytes(payload)


def _state(path: Path):
    """What is at the path (type, bytes) to prove it was left as planted."""
    st = os.lstat(path)
    return st.st_mode, st.st_ino, (path.read_bytes() if path.is_file() else None)


ME = {"host": host(), "pid": os.getpid()}
MALFORMED = [  # (id, kind, payload, the problem the error names)
    ("folder", "dir", None, "the lock file is a folder, not a lock file"),
    ("fifo", "fifo", None, "the lock file is a FIFO (named pipe), not a lock file"),
    ("empty", "file", b"", "the lock file is empty"),
    ("blank", "file", b" \n", "the lock file is empty"),
    ("non-utf8", "file", b'{"host": "\xff\xfe", "pid": 1}', "the lock file is not UTF-8 text"),
    ("not-json", "file", b"pid=12", "the lock file is not JSON"),
    ("json-list", "file", _json([ME["host"], ME["pid"]]), "the lock file holds a JSON list, not an object"),
    ("json-number", "file", b"12", "the lock file holds a JSON int, not an object"),
    ("pid-string", "file", _json({**ME, "pid": "12x", "since": 0}), "the lock file's pid '12x' is not a positive"),
    ("pid-float", "file", _json({**ME, "pid": 12.5, "since": 0}), "the lock file's pid 12.5 is not a positive"),
    ("pid-bool", "file", _json({**ME, "pid": True, "since": 0}), "the lock file's pid True is not a positive"),
    ("pid-missing", "file", _json({"host": ME["host"], "since": 0}), "the lock file's pid None is not a positive"),
    ("pid-huge", "file", _json({**ME, "pid": 2**80, "since": 0}), f"the lock file's pid {2**80} is not a positive"),
    ("since-string", "file", _json({**ME, "since": "yesterday"}), "the lock file's since 'yesterday' is not an"),
    ("since-float-dead", "file", _json({"host": ME["host"], "pid": DEAD_PID, "since": 1.5}),
     "the lock file's since 1.5 is not an integer"),
    ("host-missing", "file", _json({"pid": ME["pid"], "since": 0}), "the lock file has no host name"),
]


@pytest.mark.parametrize("kind,payload,problem", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_a_malformed_lock_file_is_a_one_line_error_naming_it_and_is_left_alone(tmp_path, kind, payload, problem):
    path = lock_path(tmp_path, "plan")
    _plant(path, kind, payload)
    before = _state(path)
    for call in (lambda: exclusive(tmp_path, "plan", "plan").__enter__(),
                 lambda: exclusive(tmp_path, "plan", "plan", wait=True, poll_s=0.01).__enter__(),
                 lambda: held_by_other(tmp_path, "plan"),
                 lambda: live_holders(tmp_path, "pl")):
        with pytest.raises(LockError) as err:
            call()
        msg = str(err.value)
        assert "\n" not in msg
        assert msg.startswith(f"{path}: {problem}"), msg
        assert _state(path) == before  # not taken for free, not rewritten


@pytest.mark.parametrize("kind,payload", [("dir", None), ("file", b"\xff\xfe[")])
def test_force_unlock_replaces_a_malformed_lock_file_but_never_a_folder(tmp_path, kind, payload):
    path = lock_path(tmp_path, "plan")
    _plant(path, kind, payload)
    if kind == "dir":
        with pytest.raises(LockError, match="is a folder, not a lock file"):
            exclusive(tmp_path, "plan", "plan", force=True).__enter__()
        assert path.is_dir()
        return
    with exclusive(tmp_path, "plan", "plan", force=True):
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert not path.exists()


@pytest.mark.parametrize("kind,payload,problem", [("fifo", None, "is a FIFO (named pipe), not a lock file"),
                                                  ("file", b"[1, 2]", "holds a JSON list, not an object")])
def test_the_cli_says_one_line_about_a_malformed_lock(tmp_path, kind, payload, problem):
    out = tmp_path / "rel"
    path = lock_path(out, "plan")
    _plant(path, kind, payload)
    proc = subprocess.run([sys.executable, "-m", "farm", "plan", "--out", str(out), "--set",
                           f'assets.gso=["{tmp_path}"]'], cwd=REPO, capture_output=True, text=True, timeout=120)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text[-2000:]
    assert "Traceback" not in text, text[-2000:]
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {path}: the lock file {problem}"), text[-2000:]
    assert os.path.lexists(path)


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="zombies are told apart through procfs")
def test_a_zombie_is_not_alive_and_its_temp_folder_is_cleared(tmp_path):
    """A killed worker nobody reaps stays a zombie: its pid answers os.kill, yet it holds nothing."""
    from parcel3d.core.io.atomic import clear_stale_temps

    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        assert pid_alive(child.pid)  # running
        (tmp_path / f".scene.partial-{host()}-{child.pid}").mkdir()
        assert clear_stale_temps(tmp_path, ".scene.partial-") == 0  # a live writer's folder stays
        child.stdin.close()
        deadline = time.time() + 30
        while time.time() < deadline:  # exited, not yet waited for: a zombie (its stat state is Z)
            state = Path(f"/proc/{child.pid}/stat").read_bytes().rsplit(b")", 1)[1].split()[0]
            if state == b"Z":
                break
            time.sleep(0.02)
        assert state == b"Z"
        os.kill(child.pid, 0)  # still answers signals...
        assert not pid_alive(child.pid)  # ...but is not alive
        assert clear_stale_temps(tmp_path, ".scene.partial-") == 1
        assert not list(tmp_path.iterdir())
    finally:
        child.wait()


def test_stale_live_and_foreign_locks(tmp_path):
    path = lock_path(tmp_path, "render-shard-00000-of-00001")
    assert not pid_alive(DEAD_PID)
    _plant(path, "file", _json({"host": host(), "pid": DEAD_PID, "since": 0, "command": "x"}))
    assert held_by_other(tmp_path, "render-shard-00000-of-00001") is None  # stale: nobody holds it
    with exclusive(tmp_path, "render-shard-00000-of-00001", "render") as p:  # taken over
        assert json.loads(p.read_text())["pid"] == os.getpid()
        assert held_by_other(tmp_path, "render-shard-00000-of-00001") is None  # it is ours
        with pytest.raises(LockError, match=r"render is already running \(pid \d+ on .* since .*this very process"):
            exclusive(tmp_path, "render-shard-00000-of-00001", "render", wait=True, poll_s=0.01).__enter__()
    assert not path.exists()
    assert live_holders(tmp_path, "render-shard-") == []  # the guard file <name>.lock.flock is no lock
    foreign = {"host": host() + "-elsewhere", "pid": os.getpid(), "since": 0}
    _plant(path, "file", _json(foreign))
    assert held_by_other(tmp_path, "render-shard-00000-of-00001") == foreign
    assert live_holders(tmp_path, "render-shard-") == [("render-shard-00000-of-00001", foreign)]
    with pytest.raises(LockError) as err:
        exclusive(tmp_path, "render-shard-00000-of-00001", "render").__enter__()
    assert str(err.value).startswith(f"{path}: render is already running (pid {os.getpid()} on {foreign['host']} "
                                     "since ")
    assert str(err.value).endswith("wait for it, pass --wait, or --force-unlock if it is gone")
    with exclusive(tmp_path, "render-shard-00000-of-00001", "render", force=True):
        assert json.loads(path.read_text())["host"] == host()
    assert not path.exists()


def test_a_lock_replaced_by_force_unlock_is_not_removed_by_its_first_owner(tmp_path):
    path = lock_path(tmp_path, "plan")
    with exclusive(tmp_path, "plan", "plan"):
        other = {"host": host(), "pid": os.getppid(), "since": 5}  # someone forced it away meanwhile
        path.unlink()
        path.write_text(json.dumps(other))
    assert json.loads(path.read_text()) == other


# --------------------------------------------------------------------------------------------
# the race: many processes on one stale lock

RACERS = 8
HOLD_S = 0.003


def _racer(release: str, name: str, index: int, commands, results, barrier) -> None:
    sys.stderr = open(os.devnull, "w")  # "waiting for ..." lines of wait=True
    from farm.locks import LockError, exclusive

    while True:
        cmd = commands.get()
        if cmd is None:
            return
        trial, wait = cmd
        try:
            barrier.wait(timeout=60)
            with exclusive(Path(release), name, "race", wait=wait, poll_s=0.001) as path:
                t0 = time.monotonic_ns()
                try:
                    names_me = json.loads(path.read_text())["pid"] == os.getpid()
                except (OSError, ValueError, KeyError):
                    names_me = False
                time.sleep(HOLD_S)
                t1 = time.monotonic_ns()
            results.put((trial, index, "held", (t0, t1, names_me)))
        except LockError as exc:
            results.put((trial, index, "refused", str(exc)))
        except BaseException:  # noqa: BLE001  (reported to the test)
            results.put((trial, index, "crash", traceback.format_exc()))


def _race(tmp_path: Path, trials: list[bool]) -> dict:
    """Run the trials (wait flag of each) with RACERS processes; {double: trials with two holders, ...}."""
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    name = "render-shard-00000-of-00001"
    path = lock_path(tmp_path, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    barrier, results = ctx.Barrier(RACERS), ctx.Queue()
    commands = [ctx.Queue() for _ in range(RACERS)]
    procs = [ctx.Process(target=_racer, args=(str(tmp_path), name, i, commands[i], results, barrier), daemon=True)
             for i in range(RACERS)]
    for p in procs:
        p.start()
    report = {"double": 0, "problems": []}
    try:
        for trial, wait in enumerate(trials):
            path.write_text(json.dumps({"host": host(), "pid": DEAD_PID, "since": 0, "command": "killed"}))
            for q in commands:
                q.put((trial, wait))
            got = [results.get(timeout=60) for _ in range(RACERS)]
            held = sorted(r[3] for r in got if r[2] == "held")
            refused = [r[3] for r in got if r[2] == "refused"]
            others = [r for r in got if r[2] not in ("held", "refused")]
            if any(b[0] < a[1] for a, b in zip(held, held[1:])):
                report["double"] += 1
            if others or not held or (wait and len(held) != RACERS):
                report["problems"].append((trial, wait, others, len(held)))
            if not all(h[2] for h in held):
                report["problems"].append((trial, "a holder found the lock file not naming it"))
            for msg in refused:
                if not (msg.startswith(f"{path}: race is already running (pid ") and f" on {host()} since " in msg):
                    report["problems"].append((trial, msg))
            if path.exists():
                report["problems"].append((trial, "lock left behind", path.read_bytes()))
                path.unlink()
    finally:
        for q in commands:
            q.put(None)
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
    return report


@pytest.mark.skipif(not hasattr(os, "fork") and sys.platform != "win32", reason="needs processes")
def test_racing_processes_on_one_stale_lock_never_hold_it_together(tmp_path):
    assert not pid_alive(DEAD_PID)
    report = _race(tmp_path, [False] * 50 + [True] * 10)
    assert report == {"double": 0, "problems": []}
