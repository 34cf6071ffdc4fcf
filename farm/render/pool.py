"""Local render backend: W persistent worker processes, crash restarts, retries, a progress bar.

Each worker is ``python -m farm worker --serve FD`` holding one Blender session; the parent
(which never imports bpy) feeds it spec lines and reads one JSON answer per scene from a pipe.
Blender's own console output goes to ``OUT/logs/worker-K.log``. A worker that dies (crash,
SIGKILL, out of memory) is restarted and its scene retried up to ``retries`` times; then the
scene is recorded as failed with the reason.

Render devices (``render.device``, core/config/devices.py): for ``gpu`` / ``auto`` the pool asks the
Blender that renders which GPUs it sees (``worker --probe-devices``), then starts one worker per
GPU (unless ``workers`` says otherwise), each pinned to its own device through its environment.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.config import devices
from parcel3d.core.config.recipe import RenderSettings
from parcel3d.core.errors import Parcel3DError

from ..paths import REPO_ROOT
from ..progress import bar, default_render_workers, stop_requested
from .worker import PROBE_PREFIX, failed_result as failed, print_summary, summarise


def worker_command(args: list[str], blender: str | None = None) -> list[str]:
    """The command line of a render worker (the bpy wheel, or a real Blender binary through its script)."""
    if blender:
        return [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                str(REPO_ROOT / "farm" / "render" / "blender_worker.py"), "--"] + args
    flags = ["-S"] if sys.flags.no_site else []  # a Python started without site-packages stays so
    return [sys.executable, *flags, "-m", "farm", "worker"] + args


def probe_devices(blender: str | None = None) -> dict:
    """``backend -> devices`` as the rendering Blender sees them (one short worker run)."""
    try:
        proc = subprocess.run(worker_command(["--probe-devices"], blender), cwd=REPO_ROOT, capture_output=True,
                              text=True, timeout=300, env={**os.environ, "PARCEL3D_NO_PROGRESS": "1"})
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise Parcel3DError(blender, f"cannot ask Blender for its render devices: {exc}") from None
    line = next((l for l in proc.stdout.splitlines() if l.startswith(PROBE_PREFIX)), None)
    if proc.returncode or line is None:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise Parcel3DError(blender, f"the device probe failed (exit {proc.returncode}): {tail[0]}")
    return json.loads(line[len(PROBE_PREFIX):])


def plan_devices(device: str, workers: int | None, blender: str | None = None,
                 cores_per_worker: int = RenderSettings().cores_per_worker) -> list[dict]:
    """Each worker's device environment; prints the one line of an ``auto`` fallback."""
    devices.check_kind(device)
    choice = devices.choose(device, probe_devices(blender)) if device != "cpu" else devices.Choice("cpu")
    if choice.note:
        print(choice.note, file=sys.stderr)
    elif choice.kind == "gpu":
        names = ", ".join(f"{k}: {d['name']}" for k, d in enumerate(choice.devices))
        print(f"render.device = {device}: {choice.backend} ({names})", file=sys.stderr)
    return devices.worker_envs(choice, workers, default_render_workers(cores_per_worker))


def _reply_channel(write_fd: int) -> tuple[str, dict]:
    """(``--serve`` value, Popen arguments) that hand the pipe's write end to the worker.

    POSIX passes the file descriptor; Windows has no ``pass_fds`` and passes the OS handle instead
    (inheritable, listed in the child's handle list; the worker reopens it with msvcrt).
    """
    if os.name != "nt":
        return str(write_fd), {"pass_fds": (write_fd,)}
    import msvcrt

    handle = msvcrt.get_osfhandle(write_fd)
    os.set_handle_inheritable(handle, True)
    info = subprocess.STARTUPINFO()
    info.lpAttributeList = {"handle_list": [handle]}
    return f"handle:{handle}", {"startupinfo": info, "close_fds": True}


class WorkerProcess:
    def __init__(self, release: Path, slot: int, threads: int, blender: str | None = None, env: dict | None = None,
                 scenes: Path | None = None):
        self.release, self.slot, self.threads, self.blender, self.scenes = release, slot, threads, blender, scenes
        self.env = env or {devices.ENV_DEVICE: "cpu"}
        self.proc = None
        self.reply = None
        self.start()

    def start(self) -> None:
        logs = self.release / layout.LOGS
        logs.mkdir(parents=True, exist_ok=True)
        read_fd, write_fd = os.pipe()
        env = {**os.environ, "PARCEL3D_THREADS": str(self.threads), "PARCEL3D_NO_PROGRESS": "1", **self.env}
        log = open(logs / f"worker-{self.slot}.log", "ab")
        serve, inherit = _reply_channel(write_fd)
        # absolute: the worker runs in the checkout (cwd=REPO_ROOT), not where --out was given
        args = ["--out", str(Path(self.release).resolve()), "--serve", serve]
        if self.scenes is not None:
            args += ["--scenes", str(Path(self.scenes).resolve())]
        cmd = worker_command(args, self.blender)
        self.proc = subprocess.Popen(cmd, cwd=REPO_ROOT, stdin=subprocess.PIPE,
                                     stdout=log, stderr=subprocess.STDOUT, env=env, text=True, **inherit)
        log.close()
        os.close(write_fd)
        self.reply = os.fdopen(read_fd, "r")
        hello = self.reply.readline()
        if not hello:
            raise RuntimeError(f"render worker {self.slot} failed to start (see {logs}/worker-{self.slot}.log)")
        self.pid = json.loads(hello)["pid"]

    def render(self, where: str, line: str) -> dict | None:
        """The worker's answer, or None when the worker died meanwhile."""
        try:
            self.proc.stdin.write(json.dumps({"where": where, "line": line}) + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            return None
        answer = self.reply.readline()
        return json.loads(answer) if answer else None

    def restart(self) -> None:
        self.stop(kill=True)
        self.start()

    def stop(self, kill: bool = False) -> None:
        if self.proc is None:
            return
        try:
            if kill:
                self.proc.kill()
            else:
                self.proc.stdin.close()
            self.proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
        if self.reply:
            self.reply.close()
        self.proc = None


def run_local(todo: list[tuple[str, str]], release: Path, workers: int | None, retries: int = 2,
              desc: str = "render", blender: str | None = None, device: str = "cpu", pre_failed: list[dict] = (),
              scenes: Path | None = None, cores_per_worker: int = RenderSettings().cores_per_worker) -> dict:
    """Render ``todo`` [(where, spec line)] with persistent processes: ``workers`` of them, or by default
    one per ``cores_per_worker`` cores (CPU) / one per GPU; ``device`` is ``render.device``.

    ``pre_failed``: results of lines refused before rendering (duplicates), counted in the summary;
    ``scenes``: write scene folders there instead of into the release (assets still from it).
    """
    release = Path(release)
    envs = plan_devices(device, workers, blender, cores_per_worker) if todo else []
    workers = len(envs)
    total_threads = os.cpu_count() or 1
    threads = max(1, total_threads // max(1, workers))
    jobs: queue.Queue = queue.Queue()
    for item in todo:
        jobs.put(item)
    results: list[dict] = list(pre_failed)
    lock = threading.Lock()
    start = time.perf_counter()
    progress = bar(len(todo), desc, unit="scene")

    def slot_loop(worker: WorkerProcess) -> None:
        try:
            while not stop_requested():  # Ctrl-C / cancel: finish the scene in hand, take no other
                try:
                    where, line = jobs.get_nowait()
                except queue.Empty:
                    return
                answer = None
                for attempt in range(retries + 1):
                    answer = worker.render(where, line)
                    if answer is not None:
                        break
                    code = worker.proc.poll() if worker.proc else None
                    answer = failed(where, f"render worker died (exit code {code}) {attempt + 1} time(s)")
                    try:
                        worker.restart()
                    except (RuntimeError, OSError) as exc:
                        with lock:
                            results.append(failed(where, f"render worker could not restart: {exc}"))
                            progress.update(1)
                        return
                with lock:
                    results.append(answer)
                    progress.update(1)
                    done = sum(r["status"] == "rendered" for r in results)
                    if done:
                        progress.set_postfix_str(f"{60 * done / (time.perf_counter() - start):.1f} img/min")
        finally:
            worker.stop()

    try:
        pool = [WorkerProcess(release, k, threads, blender, env, scenes) for k, env in enumerate(envs)]
    except (RuntimeError, OSError) as exc:  # e.g. a wrong --blender path: fail every scene, loudly
        progress.close()
        summary = summarise(results + [failed(w, f"no render worker: {exc}") for w, _ in todo],
                            time.perf_counter() - start)
        print_summary(summary)
        return summary
    threads_list = [threading.Thread(target=slot_loop, args=(w,), daemon=True) for w in pool]
    try:
        for t in threads_list:
            t.start()
        for t in threads_list:
            t.join()
    finally:
        progress.close()
    if stop_requested():
        summary = summarise(results, time.perf_counter() - start)
        print_summary(summary)
        raise KeyboardInterrupt
    while not jobs.empty():  # every worker gave up: nothing may go unreported
        where, _ = jobs.get_nowait()
        results.append(failed(where, "no render worker left"))
    summary = summarise(results, time.perf_counter() - start)
    summary["workers"] = workers
    summary["threads_per_worker"] = threads
    summary["rss_mib"] = [r.get("rss_mib") for r in results]
    print_summary(summary)
    return summary
