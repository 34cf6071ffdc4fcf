"""Checking images before anything depends on them: a texture that does not decode would render
as Blender's magenta "missing texture" and still look like a finished scene."""

from __future__ import annotations

import os

from ..errors import Parcel3DError
from ..tolerances import MAX_IMAGE_PIXELS
from .safeio import open_regular


def check_image(path: os.PathLike | str, what: str = "image") -> tuple[int, int]:
    """(width, height) of an image that fully decodes; Parcel3DError naming the file otherwise."""
    from PIL import Image

    Image.MAX_IMAGE_PIXELS = MAX_IMAGE_PIXELS
    try:
        with open_regular(path, what=what) as fh, Image.open(fh) as im:
            im.load()  # decodes every pixel: truncated or corrupt data fails here
            size = im.size
    except Parcel3DError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise Parcel3DError(path, f"{what} does not decode: {' '.join(str(exc).split()) or type(exc).__name__}") \
            from None
    if size[0] < 1 or size[1] < 1:
        raise Parcel3DError(path, f"{what} is empty ({size[0]}x{size[1]})")
    return size
