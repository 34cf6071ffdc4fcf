"""Reading JSON documents (manifests, presets, catalogs) with one-line errors naming the file."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .errors import ConfigError


def read_json_object(path: os.PathLike | str, what: str) -> dict:
    """The JSON object in ``path`` without its ``$comment``; ConfigError naming the file otherwise."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(path, f"cannot read {what}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(path, f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    if not isinstance(data, dict):
        raise ConfigError(path, f"a {what} must be a JSON object")
    data.pop("$comment", None)
    return data
