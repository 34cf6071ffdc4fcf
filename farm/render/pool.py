"""Local render backend: W persistent worker processes, crash restarts, retries, a progress bar.

Each worker is ``python -m farm worker --serve FD`` holding one Blender session; the parent
(which never imports bpy) feeds it spec lines and reads one JSON answer per scene from a pipe.
Blender's own console output goes to ``OUT/logs/worker-K.log``. A worker that dies (crash,
SIGKILL, out of memory) is restarted and its scene retried up to ``retries`` times; then the
scene is recorded as failed with the reason.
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

from ..paths import REPO_ROOT
from ..progress import bar
from .worker import print_summary, summarise


class WorkerProcess:
    def __init__(self, release: Path, slot: int, threads: int, blender: str | None = None, scenes: Path | None = None):
        self.release, self.slot, self.threads, self.blender, self.scenes = release, slot, threads, blender, scenes
        self.proc = None
        self.reply = None
        self.start()

    def start(self) -> None:
        logs = self.release / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        read_fd, write_fd = os.pipe()
        env = {**os.environ, "PARCEL3D_THREADS": str(self.threads), "PARCEL3D_NO_PROGRESS": "1"}
        log = open(logs / f"worker-{self.slot}.log", "ab")
        args = ["--out", str(self.release), "--serve", str(write_fd)]
        if self.scenes is not None:
            args += ["--scenes", str(self.scenes)]
        if self.blender:  # a real Blender binary runs the same worker through its script
            cmd = [self.blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                   str(REPO_ROOT / "farm" / "render" / "blender_worker.py"), "--"] + args
        else:
            cmd = [sys.executable, "-m", "farm", "worker"] + args
        self.proc = subprocess.Popen(cmd, cwd=REPO_ROOT, stdin=subprocess.PIPE,
                                     stdout=log, stderr=subprocess.STDOUT, pass_fds=(write_fd,), env=env, text=True)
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


def run_local(todo: list[tuple[str, str]], release: Path, workers: int, retries: int = 2,
              desc: str = "render", blender: str | None = None, pre_failed: list[dict] = (),
              scenes: Path | None = None) -> dict:
    """Render ``todo`` [(where, spec line)] with ``workers`` persistent processes.

    ``pre_failed``: results of lines refused before rendering (duplicates), counted in the summary.
    """
    release = Path(release)
    total_threads = os.cpu_count() or 1
    threads = max(1, total_threads // max(1, workers))
    jobs: queue.Queue = queue.Queue()
    for item in todo:
        jobs.put(item)
    results: list[dict] = list(pre_failed)
    lock = threading.Lock()
    start = time.perf_counter()
    progress = bar(len(todo), desc, unit="scene")

    def failed(where: str, why: str) -> dict:
        return {"where": where, "status": "failed", "timings": None, "scene": None, "error": f"{where}: {why}"}

    def slot_loop(worker: WorkerProcess) -> None:
        try:
            while True:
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
        pool = [WorkerProcess(release, k, threads, blender, scenes) for k in range(max(1, workers))] if todo else []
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
    while not jobs.empty():  # every worker gave up: nothing may go unreported
        where, _ = jobs.get_nowait()
        results.append(failed(where, "no render worker left"))
    summary = summarise(results, time.perf_counter() - start)
    summary["workers"] = workers
    summary["threads_per_worker"] = threads
    summary["rss_mib"] = [r.get("rss_mib") for r in results]
    print_summary(summary)
    return summary
