"""Operators' shared behaviour: one error report (a Parcel3DError, one line naming the file and the
problem, becomes an ERROR report and {"CANCELLED"} instead of a traceback) and one way to start a modal run."""

import functools


def reports_errors(*args, message=None):
    """Decorate an operator's ``execute`` / ``invoke`` (or a helper method returning its result): on a
    Parcel3DError, or one of the extra exception types given, call ``self.report({"ERROR"}, message)`` and
    return {"CANCELLED"}. ``message(self, exc)`` builds the text; by default ``str(exc)``.

    Use as ``@reports_errors``, ``@reports_errors(OSError)`` or
    ``@reports_errors(OSError, message=lambda self, exc: f"{self.filepath}: {exc}")``."""
    if len(args) == 1 and callable(args[0]) and not isinstance(args[0], type):
        return _decorate(args[0], (), message)
    extra = tuple(args)
    return lambda fn: _decorate(fn, extra, message)


def _decorate(fn, extra: tuple, message):
    def run(self, *args):
        from ..core.errors import Parcel3DError

        try:
            return fn(self, *args)
        except (Parcel3DError, *extra) as exc:
            self.report({"ERROR"}, message(self, exc) if message else str(exc))
            return {"CANCELLED"}

    # Blender checks the argument count of execute(self, context) / invoke(self, context, event) at
    # registration, so the wrapper keeps the wrapped method's own count
    nargs = fn.__code__.co_argcount
    if nargs == 2:
        def wrapper(self, context):
            return run(self, context)
    elif nargs == 3:
        def wrapper(self, context, event):
            return run(self, context, event)
    else:
        def wrapper(self, *args):
            return run(self, *args)
    return functools.wraps(fn)(wrapper)


def begin_modal(operator, context, interval_s: float) -> set:
    """Run ``operator`` modally: a timer every ``interval_s`` seconds, the window manager's progress
    bar (0..1000) until the operator ends it. Returns what ``invoke`` returns."""
    wm = context.window_manager
    operator._timer = wm.event_timer_add(interval_s, window=context.window)
    wm.modal_handler_add(operator)
    wm.progress_begin(0, 1000)
    return {"RUNNING_MODAL"}
