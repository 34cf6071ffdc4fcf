"""One-line error reports for batch summaries, with the full traceback kept in a log."""

from __future__ import annotations

import os
import traceback
from pathlib import Path

from parcel3d.core.errors import Parcel3DError
from parcel3d.core.layout import LOGS


def os_error_line(exc: OSError, fallback=None) -> str:
    """``<file>: <reason>`` of an OSError on one line, naming ``fallback`` (the file the command was
    working on) when the error names none, and both files of a failed rename."""
    name = exc.filename if exc.filename not in (None, "") else fallback
    if name is not None and exc.filename2 not in (None, ""):
        name = f"{os.fspath(name)} -> {os.fspath(exc.filename2)}"
    reason = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return Parcel3DError(name, reason).one_line()  # its escaping keeps a path with a newline on one line


def error_line(item, exc: BaseException) -> str:
    """``file: problem`` on one line, whatever raised."""
    if isinstance(exc, Parcel3DError):
        return str(exc)
    if isinstance(exc, OSError) and exc.filename:
        return os_error_line(exc)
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
