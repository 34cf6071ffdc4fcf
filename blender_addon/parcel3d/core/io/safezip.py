"""Safe extraction of GSO model zips: no path escapes, no links, bounded sizes.

A model zip is checked entry by entry before anything is written; extraction goes to a
temporary sibling folder that is renamed into place only when complete, so an interrupted or
rejected archive never leaves a half-extracted model behind.
"""

from __future__ import annotations

import os
import shutil
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import ArchiveError


@dataclass(frozen=True)
class ZipLimits:
    max_entries: int = 10_000
    max_total_bytes: int = 4 << 30       # 4 GiB uncompressed
    max_entry_bytes: int = 2 << 30       # 2 GiB for one file
    max_ratio: float = 1_000.0           # uncompressed / compressed, per entry (zip bombs)


def _safe_member_path(name: str, archive: str) -> PurePosixPath | None:
    """The relative path an entry may be written to, None for directories."""
    clean = name.replace("\\", "/")
    if "\x00" in clean:
        raise ArchiveError(archive, f"entry {name!r} has a NUL byte in its name")
    if clean.startswith("/") or (len(clean) > 1 and clean[1] == ":"):
        raise ArchiveError(archive, f"entry {name!r} is an absolute path")
    parts = [p for p in clean.split("/") if p not in ("", ".")]
    if any(p == ".." for p in parts):
        raise ArchiveError(archive, f"entry {name!r} escapes the target folder ('..')")
    if len(parts) > MAX_ENTRY_DEPTH:
        raise ArchiveError(archive, f"entry {name[:80]!r}... is nested {len(parts)} folders deep "
                                    f"(at most {MAX_ENTRY_DEPTH})")
    if clean.endswith("/") or not parts:
        return None
    return PurePosixPath(*parts)


#: Folders an entry may be nested in (a GSO zip has 2-3).
MAX_ENTRY_DEPTH = 32


def check_archive(zf: zipfile.ZipFile, archive: str, limits: ZipLimits) -> list[tuple[zipfile.ZipInfo, PurePosixPath]]:
    """Validate every entry; return (info, relative path) for the files to extract."""
    infos = zf.infolist()
    if len(infos) > limits.max_entries:
        raise ArchiveError(archive, f"{len(infos)} entries exceed the limit of {limits.max_entries}")
    total = 0
    seen: set[str] = set()
    members = []
    for info in infos:
        rel = _safe_member_path(info.filename, archive)
        mode = info.external_attr >> 16
        kind = stat.S_IFMT(mode)  # 0 when the tool stored permission bits only
        if kind and stat.S_ISLNK(mode):
            raise ArchiveError(archive, f"entry {info.filename!r} is a symbolic link")
        if kind and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            raise ArchiveError(archive, f"entry {info.filename!r} is not a regular file")
        if rel is None:
            continue
        key = str(rel).lower()
        if key in seen:
            raise ArchiveError(archive, f"entry {info.filename!r} appears twice")
        seen.add(key)
        if info.file_size > limits.max_entry_bytes:
            raise ArchiveError(archive, f"entry {info.filename!r} is {info.file_size} bytes, over the limit")
        if info.compress_size and info.file_size / info.compress_size > limits.max_ratio:
            raise ArchiveError(archive, f"entry {info.filename!r} has a compression ratio over {limits.max_ratio:g} (zip bomb?)")
        total += info.file_size
        if total > limits.max_total_bytes:
            raise ArchiveError(archive, f"uncompressed size exceeds {limits.max_total_bytes} bytes")
        members.append((info, rel))
    return members


def extract_zip(archive: os.PathLike | str, target: os.PathLike | str, limits: ZipLimits = ZipLimits()) -> Path:
    """Extract ``archive`` into ``target`` (created; must not exist yet) safely.

    Returns the target path. Raises :class:`ArchiveError` naming the archive on any problem;
    in that case ``target`` does not exist afterwards.
    """
    archive = os.fspath(archive)
    target = Path(target)
    tmp = target.with_name(f".{target.name}.partial-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        try:
            zf = zipfile.ZipFile(archive)
        except (zipfile.BadZipFile, OSError) as exc:
            raise ArchiveError(archive, f"not a readable zip: {exc}") from None
        with zf:
            members = check_archive(zf, archive, limits)
            tmp.mkdir(parents=True)
            for info, rel in members:
                dest = tmp.joinpath(*rel.parts)
                try:
                    dest.parent.mkdir(parents=True, exist_ok=True)
                except OSError as exc:  # e.g. an entry 'meshes' that is a file, then 'meshes/model.obj'
                    raise ArchiveError(archive, f"entry {info.filename!r} cannot be extracted: "
                                                f"{exc.strerror or exc} ({rel.parent.as_posix()})") from None
                written = 0
                try:
                    with zf.open(info) as src, open(dest, "wb") as dst:
                        while chunk := src.read(1 << 20):
                            written += len(chunk)
                            if written > info.file_size:  # header lied about the size
                                raise ArchiveError(archive, f"entry {info.filename!r} is larger than its header says")
                            dst.write(chunk)
                except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
                    raise ArchiveError(archive, f"entry {info.filename!r} is corrupt: {exc}") from None
                except OSError as exc:
                    raise ArchiveError(archive, f"cannot write {dest.name}: {exc.strerror or exc}") from None
        os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target
