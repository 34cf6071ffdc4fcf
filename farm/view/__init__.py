"""``python -m farm view``: a 3D Rerun recording of a release's scenes (optional extra: requirements-view.txt).

Only :mod:`farm.view.rerun_view` imports the Rerun SDK; :mod:`farm.view.cli` (the argument parser and
``run``) and :mod:`farm.view.scenes` (choosing scenes, shared with ``export``) do not.
"""
