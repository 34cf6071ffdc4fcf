"""Analysis commands: ``evaluate`` (AP2D / AP3D / mesh metrics), ``damage-report``, ``sides``.

All argparse lives in :mod:`farm.analysis.commands`; the math is in ``parcel3d.core.analysis``.
"""
