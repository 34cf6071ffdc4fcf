"""Farm jobs started from the GUI: ``python -m farm ...`` in a background process, with progress.

The farm is the repository's command line; the add-on finds it next to itself (a checkout) or
where the preferences say, and runs it with the checkout's ``.venv`` Python, which has the bpy
wheel and the pinned packages. Progress is read from the job's log (tqdm's ``N/M``).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

_COUNT = re.compile(r"(\d+)/(\d+) \[")


def find_checkout(preferred: str = "") -> Path | None:
    """The Parcel3D checkout holding ``farm/``: the preference, else the one this add-on sits in."""
    candidates = [Path(preferred).expanduser()] if preferred else []
    candidates.append(Path(__file__).resolve().parents[3])  # <checkout>/blender_addon/parcel3d/ui/jobs.py
    for c in candidates:
        if (c / "farm" / "__main__.py").is_file():
            return c
    return None


def farm_python(checkout: Path) -> str:
    venv = checkout / ".venv" / "bin" / "python"
    return str(venv) if venv.is_file() else sys.executable


@dataclass
class Job:
    """One running farm command; ``poll`` returns (done, fraction)."""

    label: str
    argv: list[str]
    log: Path
    process: subprocess.Popen | None = None
    returncode: int | None = None
    env: dict = field(default_factory=dict)

    def start(self, cwd: Path) -> None:
        self.log.parent.mkdir(parents=True, exist_ok=True)
        handle = open(self.log, "wb")
        env = {**os.environ, **self.env}
        env.pop("PARCEL3D_NO_PROGRESS", None)  # the progress bar is how we measure progress
        self.process = subprocess.Popen(self.argv, cwd=str(cwd), stdout=handle, stderr=subprocess.STDOUT, env=env,
                                        start_new_session=True)
        handle.close()

    def fraction(self) -> float:
        try:
            with open(self.log, "rb") as f:
                f.seek(max(0, self.log.stat().st_size - 4096))
                tail = f.read().decode("utf-8", "replace")
        except OSError:
            return 0.0
        found = _COUNT.findall(tail)
        if not found:
            return 0.0
        done, total = map(int, found[-1])
        return done / total if total else 0.0

    def poll(self) -> tuple[bool, float]:
        code = self.process.poll() if self.process else -1
        if code is None:
            return False, self.fraction()
        self.returncode = code
        return True, 1.0

    def cancel(self) -> None:
        if self.process and self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGINT)  # the farm keeps finished items and exits
                self.process.wait(timeout=20)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
            self.returncode = self.process.wait()

    def last_line(self) -> str:
        try:
            text = self.log.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        lines = [l.strip() for l in re.split(r"[\r\n]", text) if l.strip() and not l.startswith("Info:")]
        return lines[-1] if lines else ""


def farm_argv(checkout: Path, command: str, *args: str) -> list[str]:
    return [farm_python(checkout), "-m", "farm", command, *args]
