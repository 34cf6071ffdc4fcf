"""``merge``, ``validate``, ``preview``, ``stats`` and ``release`` over a release folder.

Only the scenes of the current plan count: a scene folder is taken when its spec line is in
``specs/scenes.jsonl`` and it finished with that spec's hash; other folders (an earlier,
larger plan) are ignored and counted. ``release`` verifies every file it lists first (inside the
release, re-hashed, equal to its record) and writes its files as a set: everything is built in a
hidden folder first and renamed into place at the end (SHA256SUMS last), so a failure at any step
leaves the previous release files (or none), never half of a new one.
"""

from __future__ import annotations

import io
import os
import shutil
import stat
import sys
import time
from pathlib import Path

import numpy as np

from parcel3d import __version__
from parcel3d.core import layout
from parcel3d.core.io.atomic import (WriteError, clear_stale_temps, temp_suffix, write_bytes_atomic, write_json_atomic,
                                     write_text_atomic)
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.names import SPLITS, inside
from parcel3d.core.release.omni3d import merge
from parcel3d.core.release.preview import annotated_scene, contact_sheet
from parcel3d.core.release.validate import validate_release

from ..stage_times import StageClock, table as stage_table
from .verify import read_sha256sums, verify_checksums, verify_inputs, verify_sha256sums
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


def unless_published(release: Path, what: str, produce) -> list[Path]:
    """Run ``produce(into)`` (it writes release files under ``into``, returns their paths) over the
    release, or, when the release is published (``SHA256SUMS``), into a scratch folder first: files
    that come out equal to the published bytes are left alone; a command that would change a
    checksummed file refuses, naming it. No command but ``release`` rewrites a published file."""
    release = Path(release)
    listed, problems = read_sha256sums(release)
    if problems:  # a damaged SHA256SUMS does not make a release unpublished: only 'release' may mend it
        raise ConfigError(release, f"{what} refused: {problems[0]}; run 'release' to republish as one set")
    if not listed:
        return produce(None)
    staging = release / STAGING
    scratch = staging / temp_suffix()  # removed by the next release if this run is killed
    try:
        scratch.mkdir(parents=True)
    except OSError as exc:
        raise ConfigError(scratch, f"cannot make a scratch folder for {what}: {exc.strerror or exc}") from None
    try:
        made = produce(scratch)
        changed = []
        for path in made:
            rel = Path(path).relative_to(scratch).as_posix()
            if rel in listed and sha256_file(path) != listed[rel]:
                changed.append(rel)
            elif rel not in listed and rel in {layout.dataset_name(s) for s in SPLITS}:
                changed.append(rel)  # a split the published release does not have
        if changed:
            raise ConfigError(release, f"{what} would change {len(changed)} file(s) of the published release "
                                       f"({changed[0]}{', ...' if len(changed) > 1 else ''}; listed in "
                                       f"{layout.SHA256SUMS}): run 'release' to republish as one set")
        restored = []
        for path in made:  # equal to the published bytes: a file changed since is put back
            target = release / Path(path).relative_to(scratch)
            if not target.is_file() or sha256_file(target) != sha256_file(path):
                try:
                    os.replace(path, target)
                except OSError as exc:
                    raise ConfigError(target, f"cannot restore the published file: {exc.strerror or exc}") from None
                restored.append(target.name)
        print(f"{what}: the published files are as listed in SHA256SUMS"
              + (f"; restored {', '.join(restored)}" if restored else "; nothing rewritten"))
        return [release / Path(p).relative_to(scratch) for p in made]
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
        with _quietly():
            staging.rmdir()  # only if empty: a release may be staging beside this run


def run_merge(release: Path, plan: Plan | None = None, into: Path | None = None,
              report: bool = True) -> dict[str, int]:
    """``Parcel3D_<split>.json`` from the plan's finished scenes (into ``into``, default the release)."""
    if into is None and os.path.lexists(Path(release) / layout.SHA256SUMS):
        counts: dict[str, int] = {}

        def produce(scratch):
            counts.update(run_merge(release, plan, scratch, report=False))
            return [scratch / layout.dataset_name(s) for s in counts]

        unless_published(release, "merge", produce)
        return counts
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
    if report:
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

    from parcel3d.core.io.safeio import open_regular, picture_problem
    from parcel3d.core.scenes.outputs import clipped_fraction

    limit = max_clipped_fraction(release)
    problems = []
    for spec in plan.finished:
        path = Path(release) / layout.scene_dir_rel(spec) / layout.RGB
        try:
            with open_regular(path, what="image") as fh, Image.open(fh) as im:
                share = clipped_fraction(np.asarray(im.convert("RGB")))
        except Parcel3DError as exc:
            problems.append(exc.one_line())
            continue
        except (OSError, ValueError, Image.DecompressionBombError) as exc:  # a corrupt PNG is a finding
            problems.append(f"{path}: {picture_problem(exc)}")
            continue
        if share > limit:
            problems.append(f"{path}: {100 * share:.1f}% of its pixels are clipped (limit {100 * limit:g}%)")
    return problems


def _validate_mapper():
    """Every core checks records: they are independent (ray casts and voxelisations dominate)."""
    from ..progress import default_workers, ordered_mapper

    # a record whose checker process died (out of memory, a segfault in a library) is a finding
    return ordered_mapper(default_workers(), "validate", unit="record",
                          on_error=lambda job, error: [f"{job[3]}: its checks did not finish "
                                                       f"({type(error).__name__}: the checker process died)"])


def run_validate(release: Path, datasets: Path | None = None) -> int:
    """Every record's geometry and files, every scene file against its recorded checksum, exposure."""
    plan = Plan(release)
    checked, problems = validate_release(release, datasets, _validate_mapper())
    problems += verify_checksums(release, plan)
    problems += verify_sha256sums(release)  # a published release: every listed file as published
    problems += check_exposure(release, plan)
    problems += plan.bad
    for p in problems:
        print(f"  {p}")
    print(f"validate: {checked} records checked, {len(problems)} problems")
    return 1 if problems or not checked else 0


def run_preview(release: Path, count: int = 6, into: Path | None = None, plan: Plan | None = None,
                name: str = layout.PREVIEW) -> Path:
    records = (plan or Plan(release)).records()[:count]
    if not records:
        raise ConfigError(release, "no finished scenes to preview")
    images = [annotated_scene(folder, rec) for folder, rec in records]
    labels = [f"{rec['spec']['scene_id']}  {rec['spec']['target']['model']}" for _, rec in records]
    sheet = contact_sheet(images, columns=3, labels=labels)
    path = Path(into or release) / name
    buf = io.BytesIO()
    sheet.save(buf, format="JPEG", quality=90)
    write_bytes_atomic(path, buf.getvalue())
    print(f"preview: {Path(release) / name}")
    return path


def run_preview_command(release: Path, count: int) -> Path:
    """``farm preview``: the release's ``preview.jpg`` until the folder is released; after that, a
    sheet beside it (``preview_N.jpg``), so ``sha256sum -c SHA256SUMS`` keeps passing."""
    if (Path(release) / layout.SHA256SUMS).is_file():
        path = run_preview(release, count, name=layout.preview_name(count))
        print(f"(released: {layout.PREVIEW} is checksummed and stays as it is)")
        return path
    return run_preview(release, count)


def run_preview_occluded(release: Path, count: int = 6) -> Path:
    """Contact sheet of the ``count`` least visible targets (visibility < 1), labelled with it."""
    records = [(folder, rec) for folder, rec in Plan(release).records()
               if rec["annotations"][0]["visibility"] < 1.0]
    if not records:
        raise ConfigError(release, "no finished scene has an occluded target (visibility < 1)")
    records = sorted(records, key=lambda r: (r[1]["annotations"][0]["visibility"], r[1]["spec"]["index"]))[:count]
    images = [annotated_scene(folder, rec) for folder, rec in records]
    labels = [f"{rec['spec']['scene_id']}  visibility {rec['annotations'][0]['visibility']:.2f}" for _, rec in records]
    path = Path(release) / layout.PREVIEW_OCCLUDED
    buf = io.BytesIO()
    contact_sheet(images, columns=3, labels=labels).save(buf, format="JPEG", quality=90)
    write_bytes_atomic(path, buf.getvalue())
    print(f"preview: {path} ({len(records)} occluded scenes)")
    return path


def release_files(release: Path, plan: Plan) -> list[str]:
    """Every file a release consists of (relative paths): catalog, registry and the assets it lists,
    the plan, the finished scenes of the plan, and the release's own outputs. Logs, locks, temp
    files and folders of earlier plans are not part of it; neither is any path leading outside the
    release. (``release`` itself verifies every file: see :func:`verify_inputs`.)"""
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

    def ok(rel: str) -> bool:
        try:
            return inside(release, rel, "release file").is_file()
        except Parcel3DError:
            return False

    return sorted(n for n in names if ok(n))


def write_sha256sums(release: Path, plan: Plan, into: Path | None = None) -> Path:
    """``SHA256SUMS`` (sha256sum format) over :func:`release_files`; no timings live in any of them."""
    lines = [f"{sha256_file(Path(release) / rel)}  {rel}" for rel in release_files(release, plan)
             if rel != layout.SHA256SUMS]
    out = Path(into or release) / layout.SHA256SUMS
    write_text_atomic(out, "\n".join(lines) + "\n")
    return out


def run_stats(release: Path, plan: Plan | None = None, into: Path | None = None) -> list[Path]:
    from .stats import write_stats

    if into is None and os.path.lexists(Path(release) / layout.SHA256SUMS):
        return unless_published(release, "stats", lambda scratch: run_stats(release, plan, scratch))
    paths = write_stats(Path(release), [rec for _, rec in (plan or Plan(release)).records()], into=into)
    print(f"stats: {len(paths)} plots in {Path(release) / layout.STATS}")
    return paths


#: What ``release`` publishes: these files and the ``stats/`` folder (``SHA256SUMS`` last).
def published_files() -> list[str]:
    return [layout.dataset_name(s) for s in SPLITS] + [layout.DATASHEET, layout.PREVIEW, layout.SHA256SUMS]


#: The folder inside a release where ``release`` builds its files (``.release/<host>-<pid>``).
STAGING = ".release"


def check_layout(release: Path) -> None:
    """Everything ``release`` will replace is of the kind it writes: a folder where a published
    file goes, or a file where ``stats/`` or the staging folder goes, is a one-line error (before
    anything is built)."""
    release = Path(release)
    for rel, folder, what in ([(n, False, "file") for n in published_files()]
                              + [(layout.STATS, True, "plots folder"), (STAGING, True, "staging folder")]):
        path = release / rel
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise WriteError(path, f"cannot inspect the release's {what}: {exc.strerror or exc}") from None
        if folder and not stat.S_ISDIR(st.st_mode):
            raise WriteError(path, f"is a file where the release's {what} must go (move it away); nothing published")
        if not folder and stat.S_ISDIR(st.st_mode):
            raise WriteError(path, f"is a folder where the release's file {rel} must go (move it away); "
                                   "nothing published")


def _refuse(problems: list[str], why: str) -> int:
    """Print every problem (stdout), then one error line (stderr): nothing is published."""
    for p in problems:
        print(f"  {p}")
    n = len(problems) - 1
    more = f" (and {n} more problem{'s' if n > 1 else ''}, listed above)" if n else ""
    print(f"error: {problems[0]}{more}; {why}", file=sys.stderr)
    return 1


def run_release(release: Path) -> int:
    """verify -> merge -> validate -> preview, stats, DATASHEET.md, SHA256SUMS, published as one set.

    Every input file is verified first (:func:`verify_inputs`); everything is built in
    ``.release/<host>-<pid>/`` and renamed into place only when every step succeeded, SHA256SUMS
    last (listing the digests that were verified, never hashed again). On any failure the previous
    published files are left as they were."""
    from .datasheet import write_datasheet

    release = Path(release)
    started = time.perf_counter()
    plan = Plan(release)
    if plan.missing or plan.bad:
        print(f"error: {release}: {plan.report()}; render the missing scenes first "
              f"(python -m farm render --out {release})", file=sys.stderr)
        return 1
    check_layout(release)
    digests, problems = verify_inputs(release, plan)
    if problems:
        return _refuse(problems, "nothing published")
    staging = release / STAGING
    with _quietly():
        clear_stale_temps(release, ".release-")  # staging folders of killed runs (and of older versions)
        clear_stale_temps(staging, "")
    stage = staging / temp_suffix()
    try:
        _make_stage(stage)
        new = stage / "new"
        if not run_merge(release, plan, into=new):
            print(f"error: {release}: no finished scenes", file=sys.stderr)
            return 1
        checked, problems = validate_release(release, new, _validate_mapper())
        problems += check_exposure(release, plan)
        print(f"validate: {checked} records checked, {len(problems)} problems")
        if problems or not checked:
            return _refuse(problems or [f"{release}: no records to check"],
                           "nothing published: fix them (or re-render those scenes) first")
        run_preview(release, into=new, plan=plan)
        run_stats(release, plan, into=new)
        write_datasheet(release, [rec for _, rec in plan.records()], into=new)
        for p in sorted(new.rglob("*")):
            if p.is_file():
                digests[p.relative_to(new).as_posix()] = sha256_file(p)
        digests.pop(layout.SHA256SUMS, None)
        write_text_atomic(new / layout.SHA256SUMS, "".join(f"{d}  {rel}\n" for rel, d in sorted(digests.items())))
        _publish(stage, release)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        with _quietly():
            staging.rmdir()  # only if empty: another release may be staging beside this one
    sums = release / layout.SHA256SUMS
    page = _browse_page(release)
    clock = StageClock(release, "release")
    clock.stages.append(["verify, merge, publish", round(time.perf_counter() - started, 2)])
    clock.save()
    costs = stage_table(release)
    print(f"release: {release}\n  preview:   {release / layout.PREVIEW}\n  datasheet: {release / layout.DATASHEET}"
          f"\n  checksums: {sums}" + (f"\n  browse:    {page}" if page else "") + (f"\n{costs}" if costs else ""))
    return 0


def _browse_page(release: Path) -> Path | None:
    """The release's browse page (``browse/index.html``): a view of the published files, never in
    SHA256SUMS; a failure to draw it is a warning, the release stands."""
    from ..browse.build import build_browser
    from ..progress import default_workers

    try:
        return build_browser(release, workers=default_workers())
    except (Parcel3DError, OSError) as exc:
        print(f"warning: browse page not written: {exc}", file=sys.stderr)
        return None


class _quietly:
    """Ignore OSError (best-effort clean-up)."""

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        return kind is not None and issubclass(kind, OSError)


def _make_stage(stage: Path) -> None:
    try:
        stage.mkdir(parents=True)
        (stage / "new").mkdir()
        (stage / "old").mkdir()
    except OSError as exc:
        where = Path(exc.filename) if exc.filename else stage
        problem = "a file is in the way" if isinstance(exc, (FileExistsError, NotADirectoryError)) else \
            exc.strerror or str(exc)
        raise WriteError(where, f"cannot create the release's staging folder: {problem}; nothing published") \
            from None


def _publish(stage: Path, release: Path) -> None:
    """Move the staged files (``stage/new``) into place, each by a rename. The previous SHA256SUMS
    goes aside first and the new one comes last, so an interrupted publish never leaves a SHA256SUMS
    beside files it does not describe; on any failure every rename is undone (the previous files go
    back from ``stage/old``) and the error names the path."""
    new, old = stage / "new", stage / "old"
    order = [layout.SHA256SUMS] + [n for n in published_files() if n != layout.SHA256SUMS] + [layout.STATS]
    done: list[list] = []  # [name, previous moved aside, new installed]
    try:
        for name in order:
            target = release / name
            done.append([name, False, False])
            if os.path.lexists(target):
                os.replace(target, old / name)
                done[-1][1] = True
            if name != layout.SHA256SUMS and os.path.lexists(new / name):
                os.replace(new / name, target)
                done[-1][2] = True
        os.replace(new / layout.SHA256SUMS, release / layout.SHA256SUMS)
        done[0][2] = True
    except BaseException as exc:
        for name, aside, installed in reversed(done):
            with _quietly():
                if installed:
                    os.replace(release / name, new / name)
                if aside:
                    os.replace(old / name, release / name)
        if isinstance(exc, OSError):
            where = exc.filename if exc.filename else release
            raise WriteError(where, f"cannot publish the release: {exc.strerror or exc}; the previous release files "
                                    "are kept") from None
        raise
