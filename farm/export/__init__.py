"""``python -m farm export``: a release in another tool's format (today: ``--format fiftyone``).

Only :mod:`farm.export.fiftyone_export` imports FiftyOne (optional extra: requirements-fiftyone.txt);
:mod:`farm.export.cli` (the argument parser and ``run``) does not.
"""
