"""Exception types that carry the offending file, so every failure reads as one line."""

from __future__ import annotations

import os


class Parcel3DError(Exception):
    """Base error: ``str(err)`` is one line naming the file and the problem."""

    def __init__(self, path: os.PathLike | str | None, problem: str):
        self.path = None if path is None else os.fspath(path)
        self.problem = " ".join(str(problem).split())  # keep it on one line
        super().__init__(self.one_line())

    def __reduce__(self):  # picklable across worker processes despite the two-argument __init__
        return (type(self), (self.path, self.problem))

    def one_line(self) -> str:
        if not self.path:
            return self.problem
        # a path with a newline (or another control character) is shown escaped: still one line
        shown = "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in self.path)
        return f"{shown}: {self.problem}"


class MeshError(Parcel3DError):
    """A mesh file is unreadable, truncated or geometrically unusable."""


class MetadataError(Parcel3DError):
    """A ``metadata.pbtxt`` (or other metadata) file is malformed."""


class ArchiveError(Parcel3DError):
    """A zip archive is unsafe or broken."""


class ModelError(Parcel3DError):
    """A GSO model folder lacks what a model needs."""


class ConfigError(Parcel3DError):
    """A manifest, preset or override is invalid."""
