"""Read a Parcel3D release in plain Python: ``Release(path).split("train")``.

No Blender, no PyTorch: numpy, Pillow and OpenEXR (the release's own formats). Files are read only
when asked for (``sample.image()``, ``.depth()``, ``obj.mask()``, ``obj.mesh()``), so iterating a
split of 13,000 images costs one JSON read. Every path a record names is resolved inside the
release; a record pointing elsewhere is an error naming the file. The PyTorch ``Dataset`` on top
of this is :mod:`parcel3d.dataset.torch_dataset` (imports torch; ``pip install torch``).

Example:

>>> from parcel3d.dataset import Release
>>> release = Release("out/demo")
>>> for sample in release.split("test"):
...     rgb = sample.image()            # (h, w, 3) uint8
...     depth = sample.depth()          # (h, w) float32 metres, inf where no surface
...     for obj in sample.objects:
...         obj.box_xyxy, obj.corners_cam, obj.mask(), obj.label   # label = category_id + 1
"""

from .release import ParcelObject, Release, Sample, SplitView

__all__ = ["ParcelObject", "Release", "Sample", "SplitView"]
