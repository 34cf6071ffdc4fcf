"""One-line error reports for batch summaries."""

from __future__ import annotations

from parcel3d.core.errors import Parcel3DError


def error_line(item, exc: BaseException) -> str:
    """``file: problem`` on one line, whatever raised."""
    if isinstance(exc, Parcel3DError):
        return str(exc)
    if isinstance(exc, OSError) and exc.filename:
        return f"{exc.filename}: {exc.strerror or exc}"
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{item}: {type(exc).__name__}: {text}"
