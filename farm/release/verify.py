"""What ``release`` verifies before it publishes: every file it lists inside the release (no link out
of it), re-hashed and equal to its record (registry, scene markers), and no file shared across splits."""

from __future__ import annotations

import os
from pathlib import Path

from parcel3d.core import layout
from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.hashing import sha256_file
from parcel3d.core.io.jsonfile import read_json_object
from parcel3d.core.names import check_relative, inside


def verify_checksums(release: Path, plan) -> list[str]:
    """Every file a finished scene's ``_complete.json`` lists must exist inside the release (links
    included) with that sha256."""
    return scene_files(release, plan)[1]


def _hash_inside(release: Path, rel: str, what: str, source=None) -> str:
    """sha256 of the release file ``rel``: inside the release (links included), a regular file."""
    path = inside(release, rel, what, source)
    if not os.path.lexists(path):
        raise Parcel3DError(path, "missing")
    return sha256_file(path.resolve())  # the file inside() checked, not what a link points at next


def scene_files(release: Path, plan) -> tuple[dict[str, str], list[str]]:
    """(release-relative path -> sha256, problems) of every finished scene's files: each file its
    marker lists, re-hashed and compared, and the marker itself."""
    release = Path(release)
    digests, problems = {}, []
    for spec in plan.finished:
        folder = layout.scene_dir_rel(spec)
        marker_rel = f"{folder}/{layout.COMPLETE}"
        try:
            digests[marker_rel] = _hash_inside(release, marker_rel, "scene marker")
            listed = read_json_object(release / marker_rel, "scene marker").get("sha256")
            if not isinstance(listed, dict) or not all(isinstance(v, str) for v in listed.values()):
                raise Parcel3DError(release / marker_rel, "scene marker has no sha256 table (render the scene again)")
        except Parcel3DError as exc:
            problems.append(str(exc))
            continue
        for rel, digest in sorted(listed.items()):
            path = release / folder / str(rel)
            try:
                check_relative(rel, "scene file", release / marker_rel)  # no '..' into another scene either
                actual = _hash_inside(release, f"{folder}/{rel}", "scene file", release / marker_rel)
            except Parcel3DError as exc:
                problems.append(str(exc))
                continue
            if actual != digest:
                problems.append(f"{path}: checksum differs from {layout.COMPLETE}")
            else:
                digests[f"{folder}/{rel}"] = actual
    return digests, problems


def verify_inputs(release: Path, plan) -> tuple[dict[str, str], list[str]]:
    """Everything a release publishes besides its own outputs, verified before anything is written:
    (release-relative path -> sha256, one line per problem). Every file is resolved inside the
    release (a link leading out of it is refused), re-hashed and compared with its record: an
    asset's files with the registry's ``file_sha256``, its record with the ``sha256`` they give,
    no file shared by assets of two splits, each finished scene's assets with the hashes its spec
    recorded, each scene file with its ``_complete.json``. The catalog, the registry and the files
    of ``specs/`` have no record: they are checked to be regular files inside the release."""
    from parcel3d.core.assets.registry import Registry
    from parcel3d.core.assets.spec_files import check_assets

    release = Path(release)
    digests, problems = {}, []

    def plain(rel: str, what: str) -> None:
        try:
            digests[rel] = _hash_inside(release, rel, what, release / rel)
        except Parcel3DError as exc:
            problems.append(str(exc))

    plain(layout.CATALOG, "catalog")
    plain(layout.REGISTRY, "asset registry")
    if layout.REGISTRY not in digests:
        return digests, problems
    registry = Registry.load(release)
    assets, bad = registry.verify()
    digests.update(assets)
    problems += bad
    specs_path = release / layout.SCENES_JSONL
    for spec in plan.finished:
        try:
            check_assets(spec, registry, f"{specs_path} ({spec['scene_id']})")
        except Parcel3DError as exc:
            problems.append(str(exc))
    for p in sorted((release / layout.SPECS).glob("*")):
        if not p.name.startswith(".") and (p.is_file() or p.is_symlink()):
            plain(p.relative_to(release).as_posix(), "plan file")
    scenes, bad = scene_files(release, plan)
    digests.update(scenes)
    problems += bad
    return digests, list(dict.fromkeys(problems))  # one line per problem, even if two checks found it


def read_sha256sums(release: Path) -> tuple[dict[str, str], list[str]]:
    """(release-relative path -> sha256, problems) of ``SHA256SUMS`` (``sha256sum`` format); ({}, [])
    when the release has none (not published)."""
    from parcel3d.core.io.safeio import read_text

    path = Path(release) / layout.SHA256SUMS
    if not os.path.lexists(path):
        return {}, []
    listed, problems = {}, []
    try:  # a FIFO, a folder or a huge file where SHA256SUMS should be is a problem, never "not published"
        text = read_text(path, what=layout.SHA256SUMS)
    except Parcel3DError as exc:
        return {}, [exc.one_line()]
    for n, line in enumerate(text.splitlines(), 1):
        digest, sep, rel = line.partition("  ")
        if not sep or len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            problems.append(f"{path}: line {n}: not '<sha256>  <path>'")
            continue
        if rel in listed and listed[rel] != digest:
            problems.append(f"{path}: line {n}: {rel} is listed twice with different digests")
        listed[rel] = digest
    if not listed and not problems:
        problems.append(f"{path}: lists no file")
    return listed, problems


def verify_sha256sums(release: Path) -> list[str]:
    """Every file ``SHA256SUMS`` lists exists inside the release with that digest (what
    ``sha256sum -c SHA256SUMS`` checks, with the paths kept inside the release)."""
    listed, problems = read_sha256sums(release)
    for rel, digest in sorted(listed.items()):
        try:
            got = _hash_inside(Path(release), rel, "SHA256SUMS entry", Path(release) / layout.SHA256SUMS)
        except Parcel3DError as exc:
            problems.append(f"{layout.SHA256SUMS}: {exc.one_line()}")
            continue
        if got != digest:
            problems.append(f"{layout.SHA256SUMS}: {rel}: sha256 differs from the published one (changed after "
                            "release; run 'release' again to republish)")
    return problems
