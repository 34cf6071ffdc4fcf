"""One-line error reports for batch summaries, with the full traceback kept in a log."""

from __future__ import annotations

import traceback
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.layout import LOGS


def error_line(item, exc: BaseException) -> str:
    """``file: problem`` on one line, whatever raised."""
    if isinstance(exc, Parcel3DError):
        return str(exc)
    if isinstance(exc, OSError) and exc.filename:
        return f"{exc.filename}: {exc.strerror or exc}"
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{item}: {type(exc).__name__}: {text}"


def log_failure(release: Path, stage: str, item: str, exc: BaseException | str) -> Path:
    """Append the full traceback of a failed item to ``OUT/logs/<stage>-failures.log``; return the log.

    Expected failures (bad input: a :class:`Parcel3DError`) are logged as their one line; anything
    else with the whole stack (for a worker process, the remote stack as well).
    """
    log = Path(release) / LOGS / f"{stage}-failures.log"
    if isinstance(exc, str):
        text = exc
    elif isinstance(exc, Parcel3DError) and exc.__cause__ is None:
        text = str(exc)
    else:
        text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "a", encoding="utf-8") as fh:
            fh.write(f"--- {item}\n{text.rstrip()}\n")
    except OSError:
        pass  # a full disk must not hide the original failure
    return log
