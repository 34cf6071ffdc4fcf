"""Command line of the Parcel3D farm (``python -m farm``, or the ``parcel3d`` console script).

parser    every command's options and help
policy    which shard, which render device, the run-time render settings
dispatch  what each command runs
"""

from __future__ import annotations

import sys

from parcel3d.core.errors import Parcel3DError

from .parser import build_parser
from .policy import render_settings, shard_from_env

__all__ = ["build_parser", "main", "render_settings", "shard_from_env"]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["worker"]:  # the bare worker, also what farm/render/blender_worker.py runs
        from ..render.worker import main as worker_main

        return worker_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    from ..progress import install_stop_handler

    install_stop_handler()
    try:
        from .dispatch import dispatch

        return dispatch(args)
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted; finished items are kept and the next run resumes", file=sys.stderr)
        return 130
    except OSError as exc:  # a file system refusal the command did not word itself: still one line
        from ..report import os_error_line

        print(f"error: {os_error_line(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug or an input no check foresaw: one line, the traceback kept aside
        return _unexpected(exc)


def _unexpected(exc: Exception) -> int:
    """One line for an unforeseen failure; the full traceback goes to a file in our private temp folder
    (``PARCEL3D_TRACEBACK=1`` prints it instead)."""
    import os
    import traceback

    from .. import _private_temp_folder

    text = "".join(traceback.format_exception(exc))
    if os.environ.get("PARCEL3D_TRACEBACK"):
        sys.stderr.write(text)
        return 1
    where = os.path.join(_private_temp_folder(), "last-traceback.txt")
    try:
        with open(where, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError:
        where = "(not saved)"
    print(f"error: unexpected {type(exc).__name__}: {' '.join(str(exc).split())[:300]} (a bug or an unchecked "
          f"input; traceback: {where})", file=sys.stderr)
    return 1
