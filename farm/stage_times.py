"""What each stage of a release cost, printed at the end of ``release`` (so ``make demo`` ends with it).

``plan``, ``render`` and ``release`` each record their stages' wall time in ``OUT/logs/stage_times.json``
(``samplepack`` and ``envmaps`` too, given ``--times-to OUT``);
a command's latest run replaces its entries. It is a log (not part of the published files): times
differ from run to run, the release's bytes never do.
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.atomic import write_json_atomic

FILE = "stage_times.json"
#: the order a release is made in (make demo records the sample pack and the env maps too)
COMMANDS = ("samplepack", "envmaps", "plan", "render", "release")


def _path(out: Path) -> Path:
    return Path(out) / layout.LOGS / FILE


def _read(out: Path) -> dict:
    try:
        doc = json.loads(_path(out).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


class StageClock:
    """Times the stages of one command: ``with clock.stage("damage"): ...`` then ``clock.save()``."""

    def __init__(self, out: Path, command: str):
        self.out, self.command = Path(out), command
        self.stages: list[list] = []

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.stages.append([name, round(time.perf_counter() - t0, 2)])

    def save(self) -> None:
        """Record this run (never fails the command: a log it could not write is only a missing table)."""
        doc = _read(self.out)
        doc[self.command] = self.stages
        try:
            write_json_atomic(_path(self.out), doc)
        except (OSError, Parcel3DError):
            pass


def _valid(entry) -> bool:
    return isinstance(entry, list) and len(entry) == 2 and isinstance(entry[0], str) \
        and isinstance(entry[1], (int, float))


def recorded(out: Path, command: str) -> dict[str, float]:
    """{stage: seconds} of ``command``'s latest run (empty when none was recorded)."""
    entries = _read(out).get(command)
    return {k: v for k, v in (x for x in entries if _valid(x))} if isinstance(entries, list) else {}


def table(out: Path) -> str:
    """The recorded stages as a table, commands in release order, with each command's total."""
    runs = {c: [x for x in v if _valid(x)] for c, v in _read(out).items() if isinstance(v, list)}
    order = [c for c in COMMANDS if c in runs] + sorted(c for c in runs if c not in COMMANDS)
    rows = []
    for command in order:
        for name, seconds in runs[command]:
            rows.append(f"  {command:<10} {name:<22} {seconds:8.1f} s")
        rows.append(f"  {command:<10} {'(total)':<22} {sum(s for _, s in runs[command]):8.1f} s")
    if not rows:
        return ""
    total = sum(s for c in order for _, s in runs[c])
    return ("cost by stage (wall time of each command's latest run):\n" + "\n".join(rows)
            + f"\n  {'all':<33} {total:8.1f} s")
