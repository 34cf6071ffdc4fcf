"""Named asset roots: how a catalog refers to files outside a release without machine paths.

A catalog stores the files of a model as ``gso:<path inside a GSO root>`` (the model folders and
zips under one of the manifest's ``assets.gso`` roots) or as a path relative to the catalog's own
folder (models extracted from zips). Which root holds ``gso:`` files is not stored: it is found
by content (the file's sha256), so roots may move, be renamed or reordered between runs.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import ConfigError, ModelError
from ..io.hashing import sha256_file
from ..names import check_relative, inside

GSO = "gso:"

_SHA_CACHE: dict[tuple, str] = {}


def cached_sha256(path: os.PathLike | str) -> str:
    """sha256 of a file, cached by (path, size, mtime): a rewritten file is hashed again."""
    st = os.stat(path)
    key = (os.fspath(Path(path).resolve()), st.st_size, st.st_mtime_ns)
    if key not in _SHA_CACHE:
        _SHA_CACHE[key] = sha256_file(path)
    return _SHA_CACHE[key]


def root_base(root: os.PathLike | str) -> Path:
    """The folder ``gso:`` paths are relative to: the root itself, or the parent of a root that is
    one model folder or one zip."""
    from ..catalog.gso import is_model_folder

    root = Path(root).resolve()
    return root.parent if root.is_file() or is_model_folder(root) else root


class Roots:
    """The GSO roots of a run and the folder a catalog lives in (its ``home``)."""

    def __init__(self, gso: list[os.PathLike | str], home: os.PathLike | str):
        self.gso = [Path(r) for r in gso]
        self.bases = [root_base(r) for r in gso]
        self.home = Path(home).resolve()

    def ref(self, path: os.PathLike | str) -> str:
        """The stored form of an absolute ``path``."""
        p = Path(path).resolve()
        for base in [self.home] + self.bases:
            try:
                rel = p.relative_to(base).as_posix()
            except ValueError:
                continue
            return rel if base == self.home else GSO + rel
        raise ModelError(p, "lies in no GSO root and not beside the catalog")

    def resolve(self, ref: str, sha256: str | None = None, source=None) -> Path:
        """The file a stored path names; with ``sha256``, the one with that content."""
        if not ref.startswith(GSO):
            return inside(self.home, ref, "catalog path", source)
        rel = ref[len(GSO):]
        check_relative(rel, "catalog path", source)
        seen = []
        for base in self.bases:
            candidate = inside(base, rel, "catalog path", source)
            if candidate.is_file():
                if sha256 is None or cached_sha256(candidate) == sha256:
                    return candidate
                seen.append(str(candidate))
        if seen:
            raise ConfigError(source, f"{ref}: the file changed since it was catalogued ({seen[0]}); re-run catalog")
        raise ConfigError(source, f"{ref}: not found in the GSO roots ({', '.join(map(str, self.bases)) or 'none'})")
