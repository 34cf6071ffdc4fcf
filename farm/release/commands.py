"""``merge``, ``validate`` and ``preview`` over a release folder."""

from __future__ import annotations

import hashlib
import io
import json
import sys
from pathlib import Path

from parcel3d import __version__
from parcel3d.core import grouping
from parcel3d.core.objio import write_bytes_atomic, write_text_atomic
from parcel3d.core.omni3d import merge
from parcel3d.core.preview import annotated_scene, contact_sheet
from parcel3d.core.validate import validate_release


def scene_records(release: Path) -> list[tuple[Path, dict]]:
    """(folder, annotations.json) of every finished scene, in scene-index order."""
    out = []
    for marker in sorted((release / "scenes").glob("*/*/_complete.json")):
        rec = json.loads((marker.parent / "annotations.json").read_text(encoding="utf-8"))
        out.append((marker.parent, rec))
    return sorted(out, key=lambda fr: fr[1]["image"]["id"])


def run_merge(release: Path) -> dict[str, int]:
    records = scene_records(release)
    counts = {}
    for split in grouping.SPLITS:
        chosen = [r for _, r in records if r["spec"]["split"] == split]
        if not chosen:
            continue
        path = release / f"Parcel3D_{split}.json"
        write_text_atomic(path, json.dumps(merge(chosen, split, __version__), sort_keys=True) + "\n")
        counts[split] = len(chosen)
    print("merge: " + ", ".join(f"{k} {v} images -> Parcel3D_{k}.json" for k, v in counts.items()))
    return counts


def run_validate(release: Path) -> int:
    """Every record's geometry and files, and every scene file against its recorded checksum."""
    checked, problems = validate_release(release)
    problems += verify_checksums(release)
    for p in problems:
        print(f"  {p}")
    print(f"validate: {checked} records checked, {len(problems)} problems")
    return 1 if problems or not checked else 0


def run_preview(release: Path, count: int = 6) -> Path:
    records = scene_records(release)[:count]
    if not records:
        raise SystemExit(f"error: {release}: no finished scenes to preview")
    images = [annotated_scene(folder, rec) for folder, rec in records]
    labels = [f"{rec['spec']['scene_id']}  {rec['spec']['target']['model']}" for _, rec in records]
    sheet = contact_sheet(images, columns=3, labels=labels)
    path = release / "preview.jpg"
    buf = io.BytesIO()
    sheet.save(buf, format="JPEG", quality=90)
    write_bytes_atomic(path, buf.getvalue())
    print(f"preview: {path}")
    return path


def verify_checksums(release: Path) -> list[str]:
    """Every file a scene's ``_complete.json`` lists must exist with that sha256."""
    problems = []
    for marker in sorted((release / "scenes").glob("*/*/_complete.json")):
        folder = marker.parent
        for rel, digest in json.loads(marker.read_text())["sha256"].items():
            path = folder / rel
            if not path.is_file():
                problems.append(f"{path}: missing")
            elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
                problems.append(f"{path}: checksum differs from _complete.json")
    return problems


def write_sha256sums(release: Path) -> Path:
    """``SHA256SUMS`` over the release's files (sha256sum format), without logs and temp files."""
    lines = []
    for path in sorted(release.rglob("*")):
        rel = path.relative_to(release)
        if not path.is_file() or rel.parts[0] in ("logs", "extracted") or rel.name == "SHA256SUMS" \
                or any(part.startswith(".") for part in rel.parts):
            continue
        lines.append(f"{hashlib.sha256(path.read_bytes()).hexdigest()}  {rel.as_posix()}")
    out = release / "SHA256SUMS"
    write_text_atomic(out, "\n".join(lines) + "\n")
    return out


def run_stats(release: Path) -> list[Path]:
    from .stats import write_stats

    paths = write_stats(release, [rec for _, rec in scene_records(release)])
    print(f"stats: {len(paths)} plots in {release / 'stats'}")
    return paths


def run_release(release: Path) -> int:
    """merge -> validate (+ checksums) -> preview, stats, DATASHEET.md, SHA256SUMS."""
    from .datasheet import write_datasheet

    release = Path(release)
    if not run_merge(release):
        print(f"error: {release}: no finished scenes", file=sys.stderr)
        return 1
    if run_validate(release):
        print("release: NOT written: fix the problems above (or re-render those scenes) first", file=sys.stderr)
        return 1
    preview = run_preview(release)
    run_stats(release)
    sheet = write_datasheet(release, [rec for _, rec in scene_records(release)])
    sums = write_sha256sums(release)
    print(f"release: {release}\n  preview:   {preview}\n  datasheet: {sheet}\n  checksums: {sums}")
    return 0
