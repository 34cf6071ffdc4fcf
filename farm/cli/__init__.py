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
