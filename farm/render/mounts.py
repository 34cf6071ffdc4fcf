"""Where a cluster node sees the release: its own mount point, and proof that it is the same release.

Specs and annotations hold no machine path, so a node may mount the release anywhere. A node
started with ``PARCEL3D_MOUNTS`` set (``ray start`` passes its environment to the actors it runs)
maps the driver's path onto its own: ``FROM=TO`` pairs separated by ``os.pathsep``; the longest
``FROM`` that is a leading part of the driver's release path is replaced by its ``TO``. Without the
variable, the node uses the driver's path as it is (a shared file system at the same mount point).

Before an actor renders anything it checks that the folder it found is the very release the driver
renders: the driver writes a run token (a random id, not content) into ``OUT/logs/`` and the actor
must read the same token there. A node whose mount leads to another folder (a stale copy, an empty
mount point) fails with one line naming the path, renders nothing, and its scenes go to the others.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path, PurePath

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.io.atomic import write_text_atomic
from parcel3d.core.layout import LOGS

ENV_MOUNTS = "PARCEL3D_MOUNTS"
TOKEN_PREFIX = ".ray-run-"


def _pairs(spec: str) -> list[tuple[PurePath, PurePath]]:
    out = []
    for item in filter(None, (s.strip() for s in spec.split(os.pathsep))):
        src, sep, dst = item.partition("=")
        if not sep or not src or not dst:
            raise Parcel3DError(ENV_MOUNTS, f"{item!r} is not FROM=TO (pairs separated by {os.pathsep!r})")
        if not (PurePath(src).is_absolute() and PurePath(dst).is_absolute()):
            raise Parcel3DError(ENV_MOUNTS, f"{item!r}: FROM and TO must be absolute paths of this node's system")
        out.append((PurePath(src), PurePath(dst)))
    return out


def node_path(driver_path: str, env: dict | None = None) -> Path:
    """Where this node sees ``driver_path`` (see the module's docstring)."""
    env = os.environ if env is None else env
    path = PurePath(driver_path)
    best = None
    for src, dst in _pairs(env.get(ENV_MOUNTS, "")):
        if (path == src or src in path.parents) and (best is None or len(src.parts) > len(best[0].parts)):
            best = (src, dst)
    if best is None:
        return Path(path)
    return Path(best[1]).joinpath(*path.parts[len(best[0].parts):])


def write_token(release: Path) -> str:
    """A new run token in ``release``'s logs folder; returns it."""
    token = uuid.uuid4().hex
    write_text_atomic(Path(release) / LOGS / f"{TOKEN_PREFIX}{token}", token + "\n")
    return token


def remove_token(release: Path, token: str) -> None:
    try:
        (Path(release) / LOGS / f"{TOKEN_PREFIX}{token}").unlink()
    except OSError:
        pass


def node_release(driver_paths, token: str, env: dict | None = None) -> Path:
    """This node's path of the driver's release, checked by the run token; a one-line error otherwise.

    ``driver_paths``: the release as the driver named it (absolute) and, if it differs, with its links
    resolved; a mount is matched against each in turn (``/shared`` may be a link to ``/net/fs1``)."""
    candidates = [driver_paths] if isinstance(driver_paths, str) else list(dict.fromkeys(driver_paths))
    tried = []
    for driver_path in candidates:
        path = node_path(driver_path, env)
        marker = path / LOGS / f"{TOKEN_PREFIX}{token}"
        try:
            if marker.read_text(encoding="utf-8").strip() == token:
                return path
        except OSError:
            pass
        tried.append((driver_path, path))
    driver_path, path = tried[0]
    mapped = "" if path == Path(driver_path) else f" (mapped from {driver_path} by {ENV_MOUNTS})"
    raise Parcel3DError(path, f"not the release this run renders{mapped}: its run token is missing; "
                              f"mount the release here or set {ENV_MOUNTS}=DRIVER_PATH=NODE_PATH on this node")
