"""A PyTorch ``Dataset`` over a release split, in torchvision's detection convention.

Imports torch (``pip install torch``, the project's optional extra ``torch``); the rest of
:mod:`parcel3d.dataset` does not. Item ``i`` is ``(image, target)``:

- ``image``: (3, h, w) float32 in [0, 1];
- ``target["boxes"]``: (n, 4) float32 ``[x0, y0, x1, y1]`` (tight 2D boxes, pixel edges);
- ``target["labels"]``: (n,) int64, ``category_id + 1`` (1 normal box, 2 damaged box; 0 is background);
- ``target["masks"]``: (n, h, w) uint8 visible pixels; ``target["boxes3d"]``: (n, 8, 3) float32 camera-frame
  corners (metres); ``target["K"]``: (3, 3) float32; ``target["image_id"]``: int;
- with ``depth=True``, ``target["depth"]``: (h, w) float32 metres, ``inf`` where no surface.

Use ``collate`` as the DataLoader's ``collate_fn`` (images differ in their number of objects).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from .release import Release


class ParcelDataset(Dataset):
    """``ParcelDataset(release_path, "train")``; ``transforms(image, target)`` is applied last if given."""

    def __init__(self, release, split: str, depth: bool = False, transforms=None):
        self.view = (release if isinstance(release, Release) else Release(release)).split(split)
        self.depth, self.transforms = depth, transforms

    def __len__(self) -> int:
        return len(self.view)

    def __getitem__(self, index: int):
        sample = self.view[index]
        width, height = sample.size
        image = torch.from_numpy(np.ascontiguousarray(sample.image().transpose(2, 0, 1))).float().div_(255.0)
        objects = sample.objects
        target = {
            "image_id": sample.image_id,
            "boxes": torch.tensor(np.array([o.box_xyxy for o in objects]).reshape(-1, 4), dtype=torch.float32),
            "labels": torch.tensor([o.label for o in objects], dtype=torch.int64),
            "masks": torch.from_numpy(np.array([o.mask() for o in objects], dtype=np.uint8).reshape(-1, height, width)),
            "boxes3d": torch.tensor(np.array([o.corners_cam for o in objects]).reshape(-1, 8, 3), dtype=torch.float32),
            "K": torch.tensor(sample.K, dtype=torch.float32),
        }
        if self.depth:
            target["depth"] = torch.from_numpy(sample.depth())
        if self.transforms is not None:
            image, target = self.transforms(image, target)
        return image, target


def collate(batch):
    """A batch as (tuple of images, tuple of targets), torchvision's detection convention."""
    return tuple(zip(*batch))
