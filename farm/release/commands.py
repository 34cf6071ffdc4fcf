"""``merge``, ``validate``, ``preview``, ``stats`` and ``release`` over a release folder.

Only the scenes of the current plan count: a scene folder is taken when its spec line is in
``specs/scenes.jsonl`` and it finished with that spec's hash; other folders (an earlier,
larger plan) are ignored and counted. ``release`` writes its files as a set: everything is built
in a hidden folder first and moved into place at the end, so a full disk leaves the previous
release files (or none), never half of a new one.
"""

from __future__ import annotations

import io
import shutil
import sys
from pathlib import Path

import numpy as np

from parcel3d import __version__
from parcel3d.core import layout
from parcel3d.core.io.atomic import (clear_stale_temps, temp_suffix, write_bytes_atomic, write_json_atomic, write_text_atomic)
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.names import SPLITS
from parcel3d.core.release.omni3d import merge
from parcel3d.core.release.preview import annotated_scene, contact_sheet
from parcel3d.core.release.validate import validate_release

from ..render.worker import is_complete, parse_line, read_specs


class Plan:
    """The current plan's scenes and which of them are finished."""

    def __init__(self, release: Path):
        self.release = Path(release)
        specs_path = self.release / layout.SCENES_JSONL
        if not specs_path.is_file():
            raise ConfigError(specs_path, "missing: this folder has no plan (run 'python -m farm plan')")
        self.specs, self.bad = [], []
        for n, line in read_specs(specs_path):
            try:
                self.specs.append(parse_line(f"{specs_path}:{n}", line))
            except Parcel3DError as exc:
                self.bad.append(str(exc))
        ids = [s["scene_id"] for s in self.specs]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise ConfigError(specs_path, f"scene_id {dup!r} appears more than once")
        self.finished = [s for s in self.specs if is_complete(self.release, s)]
        self.missing = [s for s in self.specs if s not in self.finished]
        planned = {layout.scene_dir_rel(s) for s in self.specs}
        self.others = sorted(p.parent.relative_to(self.release).as_posix()
                             for p in (self.release / layout.SCENES).glob(f"*/*/{layout.COMPLETE}")
                             if p.parent.relative_to(self.release).as_posix() not in planned)

    def records(self) -> list[tuple[Path, dict]]:
        """(folder, annotations.json) of every finished scene of the plan, in scene-index order."""
        out = []
        for spec in self.finished:
            folder = self.release / layout.scene_dir_rel(spec)
            out.append((folder, read_json_object(folder / layout.ANNOTATIONS, "scene annotations")))
        return out

    def report(self) -> str:
        text = f"{len(self.finished)} of {len(self.specs)} planned scenes finished"
        if self.bad:
            text += f", {len(self.bad)} unreadable spec lines"
        if self.others:
            text += f"; ignored {len(self.others)} scene folders not in the current plan"
        return text


def run_merge(release: Path, plan: Plan | None = None, into: Path | None = None) -> dict[str, int]:
    """``Parcel3D_<split>.json`` from the plan's finished scenes (into ``into``, default the release)."""
    plan = plan or Plan(release)
    records = [r for _, r in plan.records()]
    counts = {}
    for split in SPLITS:
        chosen = [r for r in records if r["spec"]["split"] == split]
        path = Path(into or release) / layout.dataset_name(split)
        if not chosen:
            if into is None:
                path.unlink(missing_ok=True)  # a split the plan no longer has
            continue
        write_json_atomic(path, merge(chosen, split, __version__), indent=None)
        counts[split] = len(chosen)
    print(f"merge: {plan.report()}; " + (", ".join(f"{k} {v} images -> {layout.dataset_name(k)}"
                                                   for k, v in counts.items()) or "nothing to merge"))
    return counts


def max_clipped_fraction(release: Path) -> float:
    """How much of an image may be saturated (blown-out highlights): the release recipe's
    ``release.max_clipped_fraction`` (the default when the release has no resolved manifest)."""
    from parcel3d.core.config.manifest import load_resolved
    from parcel3d.core.config.recipe import Recipe

    planned = Path(release) / layout.RESOLVED_MANIFEST
    return (load_resolved(planned) if planned.is_file() else Recipe()).release.max_clipped_fraction


def check_exposure(release: Path, plan: Plan) -> list[str]:
    """Every finished image's clipped fraction, measured again from its rgb.png."""
    from PIL import Image

    from parcel3d.core.scenes.outputs import clipped_fraction

    limit = max_clipped_fraction(release)
    problems = []
    for spec in plan.finished:
        path = Path(release) / layout.scene_dir_rel(spec) / layout.RGB
        with Image.open(path) as im:
            share = clipped_fraction(np.asarray(im.convert("RGB")))
        if share > limit:
            problems.append(f"{path}: {100 * share:.1f}% of its pixels are clipped (limit {100 * limit:g}%)")
    return problems


def run_validate(release: Path, datasets: Path | None = None) -> int:
    """Every record's geometry and files, every scene file against its recorded checksum, exposure."""
    plan = Plan(release)
    checked, problems = validate_release(release, datasets)
    problems += verify_checksums(release, plan)
    problems += check_exposure(release, plan)
    problems += plan.bad
    for p in problems:
        print(f"  {p}")
    print(f"validate: {checked} records checked, {len(problems)} problems")
    return 1 if problems or not checked else 0


def run_preview(release: Path, count: int = 6, into: Path | None = None, plan: Plan | None = None) -> Path:
    records = (plan or Plan(release)).records()[:count]
    if not records:
        raise ConfigError(release, "no finished scenes to preview")
    images = [annotated_scene(folder, rec) for folder, rec in records]
    labels = [f"{rec['spec']['scene_id']}  {rec['spec']['target']['model']}" for _, rec in records]
    sheet = contact_sheet(images, columns=3, labels=labels)
    path = Path(into or release) / layout.PREVIEW
    buf = io.BytesIO()
    sheet.save(buf, format="JPEG", quality=90)
    write_bytes_atomic(path, buf.getvalue())
    print(f"preview: {Path(release) / layout.PREVIEW}")
    return path


#: The on-demand sheet of occluded scenes (beside the release's files, never in SHA256SUMS).
PREVIEW_OCCLUDED = "preview_occluded.jpg"


def run_preview_occluded(release: Path, count: int = 6) -> Path:
    """Contact sheet of the ``count`` least visible targets (visibility < 1), labelled with it."""
    records = [(folder, rec) for folder, rec in Plan(release).records()
               if rec["annotations"][0]["visibility"] < 1.0]
    if not records:
        raise ConfigError(release, "no finished scene has an occluded target (visibility < 1)")
    records = sorted(records, key=lambda r: (r[1]["annotations"][0]["visibility"], r[1]["spec"]["index"]))[:count]
    images = [annotated_scene(folder, rec) for folder, rec in records]
    labels = [f"{rec['spec']['scene_id']}  visibility {rec['annotations'][0]['visibility']:.2f}" for _, rec in records]
    path = Path(release) / PREVIEW_OCCLUDED
    buf = io.BytesIO()
    contact_sheet(images, columns=3, labels=labels).save(buf, format="JPEG", quality=90)
    write_bytes_atomic(path, buf.getvalue())
    print(f"preview: {path} ({len(records)} occluded scenes)")
    return path


def verify_checksums(release: Path, plan: Plan) -> list[str]:
    """Every file a finished scene's ``_complete.json`` lists must exist with that sha256."""
    problems = []
    for spec in plan.finished:
        folder = Path(release) / layout.scene_dir_rel(spec)
        for rel, digest in read_json_object(folder / layout.COMPLETE, "scene marker")["sha256"].items():
            path = folder / rel
            if not path.is_file():
                problems.append(f"{path}: missing")
            elif sha256_file(path) != digest:
                problems.append(f"{path}: checksum differs from {layout.COMPLETE}")
    return problems


def release_files(release: Path, plan: Plan) -> list[str]:
    """Every file a release consists of (relative paths): catalog, registry and the assets it lists,
    the plan, the finished scenes of the plan, and the release's own outputs. Logs, locks, temp
    files and folders of earlier plans are not part of it."""
    from parcel3d.core.assets.registry import Registry

    release = Path(release)
    names = {layout.CATALOG, layout.REGISTRY}
    registry = Registry.load(release)
    for asset in registry.assets.values():
        names.update(asset["files"].values())
    for p in (release / layout.SPECS).glob("*"):
        if p.is_file() and not p.name.startswith("."):
            names.add(p.relative_to(release).as_posix())
    for spec in plan.finished:
        folder = layout.scene_dir_rel(spec)
        marker = read_json_object(release / folder / layout.COMPLETE, "scene marker")
        names.update(f"{folder}/{rel}" for rel in marker["sha256"])
        names.add(f"{folder}/{layout.COMPLETE}")
    for split in SPLITS:
        names.add(layout.dataset_name(split))
    names.update({layout.DATASHEET, layout.PREVIEW})
    names.update(p.relative_to(release).as_posix() for p in (release / layout.STATS).glob("*.png"))
    return sorted(n for n in names if (release / n).is_file())


def write_sha256sums(release: Path, plan: Plan, into: Path | None = None) -> Path:
    """``SHA256SUMS`` (sha256sum format) over :func:`release_files`; no timings live in any of them."""
    lines = [f"{sha256_file(Path(release) / rel)}  {rel}" for rel in release_files(release, plan)
             if rel != layout.SHA256SUMS]
    out = Path(into or release) / layout.SHA256SUMS
    write_text_atomic(out, "\n".join(lines) + "\n")
    return out


def run_stats(release: Path, plan: Plan | None = None, into: Path | None = None) -> list[Path]:
    from .stats import write_stats

    paths = write_stats(Path(release), [rec for _, rec in (plan or Plan(release)).records()], into=into)
    print(f"stats: {len(paths)} plots in {Path(release) / layout.STATS}")
    return paths


def run_release(release: Path) -> int:
    """merge -> validate (+ checksums) -> preview, stats, DATASHEET.md, SHA256SUMS, as one set."""
    from .datasheet import write_datasheet

    release = Path(release)
    plan = Plan(release)
    if plan.missing or plan.bad:
        print(f"error: {release}: {plan.report()}; render the missing scenes first "
              f"(python -m farm render --out {release})", file=sys.stderr)
        return 1
    clear_stale_temps(release, ".release-")  # staging folders of killed release runs
    stage = release / f".release-{temp_suffix()}"
    shutil.rmtree(stage, ignore_errors=True)
    try:
        stage.mkdir(parents=True)
        if not run_merge(release, plan, into=stage):
            print(f"error: {release}: no finished scenes", file=sys.stderr)
            return 1
        if run_validate(release, datasets=stage):
            print("release: NOT written: fix the problems above (or re-render those scenes) first", file=sys.stderr)
            return 1
        run_preview(release, into=stage, plan=plan)
        run_stats(release, plan, into=stage)
        write_datasheet(release, [rec for _, rec in plan.records()], into=stage)
        _publish(stage, release)
        sums = write_sha256sums(release, plan)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    print(f"release: {release}\n  preview:   {release / layout.PREVIEW}\n  datasheet: {release / layout.DATASHEET}"
          f"\n  checksums: {sums}")
    return 0


def _publish(stage: Path, release: Path) -> None:
    """Move the staged release files into place (each rename atomic; stats/ as a folder)."""
    import os

    for split in SPLITS:
        if not (stage / layout.dataset_name(split)).is_file():
            (release / layout.dataset_name(split)).unlink(missing_ok=True)
    for p in sorted(stage.rglob("*")):
        if p.is_file():
            target = release / p.relative_to(stage)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, target)
