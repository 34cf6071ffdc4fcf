"""Farm jobs started from the GUI: the farm's command line in a background process, with progress.

Two ways to run the farm, the first that applies:

- a **checkout** named in the preferences: ``<checkout>/.venv/bin/python -m farm ...`` (a developer's
  setup; the venv has the bpy wheel and the pinned packages);
- the farm **bundled in the extension** (``farm/`` beside this package, shipped in the zip): Blender's
  own binary, ``bpy.app.binary_path -b --factory-startup --python farm/blender_main.py -- ...``, with
  the extension's wheels on ``sys.path`` (``PARCEL3D_SITE``); under the bpy module (no binary), the
  same script with this Python;
- else the checkout this add-on sits in (``blender_addon/parcel3d`` of a repository).

Progress is read from the job's log (tqdm's ``N/M``).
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
ADDON_ROOT = Path(__file__).resolve().parents[1]  # the installed extension, or <checkout>/blender_addon/parcel3d


def find_checkout(preferred: str = "") -> Path | None:
    """The Parcel3D checkout holding ``farm/``: the preference, else the one this add-on sits in."""
    candidates = [Path(preferred).expanduser()] if preferred else []
    candidates.append(ADDON_ROOT.parents[1])  # <checkout>/blender_addon/parcel3d
    for c in candidates:
        if (c / "farm" / "__main__.py").is_file():
            return c
    return None


def bundled_farm() -> Path | None:
    """The extension folder when the farm ships inside it (an install from the zip)."""
    return ADDON_ROOT if (ADDON_ROOT / "farm" / "blender_main.py").is_file() else None


def farm_python(checkout: Path) -> str:
    for venv in (checkout / ".venv" / "bin" / "python", checkout / ".venv" / "Scripts" / "python.exe"):
        if venv.is_file():
            return str(venv)
    return sys.executable


@dataclass(frozen=True)
class Runner:
    """How farm commands run: ``argv(command, *args)``, from ``cwd``, with ``env`` added."""

    kind: str  # "checkout" or "bundled"
    root: Path
    prefix: tuple
    env: tuple = ()

    def argv(self, *args: str) -> list[str]:
        return [*self.prefix, *args]


def _site_folders() -> list[str]:
    """Folders of this process's packages (Blender's own, the extensions' wheels) for the job's sys.path."""
    return [p for p in sys.path if p and Path(p).name in ("site-packages", "dist-packages") and Path(p).is_dir()]


def find_runner(preferred_checkout: str = "", binary: str = "") -> Runner | None:
    """The preference's checkout, else the bundled farm, else the checkout around the add-on."""
    if preferred_checkout:
        checkout = find_checkout(preferred_checkout)
        if checkout is not None:
            return Runner("checkout", checkout, (farm_python(checkout), "-m", "farm"))
    bundled = bundled_farm()
    if bundled is not None:
        entry = str(bundled / "farm" / "blender_main.py")
        if binary and Path(binary).is_file():  # a real Blender: run the farm inside another one
            prefix = (binary, "-b", "--factory-startup", "--python-exit-code", "1", "--python", entry, "--")
        else:  # the bpy module: this Python runs it (and keeps running without site-packages if so started)
            prefix = (sys.executable, *(["-S"] if sys.flags.no_site else []), entry)
        return Runner("bundled", bundled, prefix, (("PARCEL3D_SITE", os.pathsep.join(_site_folders())),))
    checkout = find_checkout(preferred_checkout)
    if checkout is not None:
        return Runner("checkout", checkout, (farm_python(checkout), "-m", "farm"))
    return None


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
        env.setdefault("PARCEL3D_PROGRESS_INTERVAL", "0.5")  # redrawn into the log often enough for the panel
        group = {"creationflags": subprocess.CREATE_NEW_PROCESS_GROUP} if os.name == "nt" else \
            {"start_new_session": True}  # its own process group: cancel reaches the farm's workers too
        self.process = subprocess.Popen(self.argv, cwd=str(cwd), stdout=handle, stderr=subprocess.STDOUT, env=env,
                                        **group)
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
            if os.name == "nt":  # no process-group signals: end the job's process tree (finished items are kept)
                subprocess.run(["taskkill", "/T", "/F", "/PID", str(self.process.pid)], capture_output=True)
                self.returncode = self.process.wait()
                return
            try:
                os.killpg(self.process.pid, signal.SIGINT)  # the farm keeps finished items and exits
                self.process.wait(timeout=20)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
            code = self.process.wait()
            # killed by our SIGINT itself (it came before the farm's handler was in place): the same cancel
            self.returncode = 130 if code == -signal.SIGINT else code

    def last_line(self) -> str:
        try:
            text = self.log.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        lines = [l.strip() for l in re.split(r"[\r\n]", text) if l.strip() and not l.startswith("Info:")]
        return lines[-1] if lines else ""
