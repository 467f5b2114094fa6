"""Camera frames in and out: load PNG/TIFF, reduce to one mono channel, know full scale.

Images are 2-D arrays indexed ``[row, column] = [v, u]`` (px, origin at the centre of the
top-left pixel). Integer frames keep their dtype (uint8, or uint16 also for 10/12/14-bit
data in 16-bit words); anything else becomes float32.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from linecal_env.vision.errors import UnreadableImage

# Bit depths a camera may deliver inside a uint16 container.
_UINT16_BIT_DEPTHS = (8, 10, 12, 14, 16)


def as_mono(image: np.ndarray, source: str | None = None) -> np.ndarray:
    """Return ``image`` as a 2-D mono array (uint8, uint16 or float32), or raise UnreadableImage.

    Colour (BGR/BGRA, as OpenCV loads them) is converted with the usual luma weights; a
    grey+alpha pair keeps the grey channel. ``source`` (a path or a camera name) is put on
    the error as its ``path``.
    """
    try:
        return _mono(image)
    except UnreadableImage as error:
        if source is None:
            raise
        raise UnreadableImage(error.detail, path=source) from None


def _mono(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise UnreadableImage(f"expected a numpy array, got {type(image).__name__}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] in (2, 3, 4):
        if image.shape[2] == 2:
            image = image[:, :, 0]
        else:
            if image.dtype not in (np.uint8, np.uint16, np.float32):
                image = image.astype(np.float32)
            code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
            image = cv2.cvtColor(np.ascontiguousarray(image), code)
    if image.ndim != 2:
        raise UnreadableImage(f"expected a 2-D mono image, got shape {image.shape}")
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise UnreadableImage(f"image of {image.shape[1]}x{image.shape[0]} px is too small")
    if image.dtype == np.bool_ or not (np.issubdtype(image.dtype, np.integer)
                                       or np.issubdtype(image.dtype, np.floating)):
        raise UnreadableImage(f"unsupported pixel type {image.dtype}")
    if image.dtype not in (np.uint8, np.uint16):
        image = image.astype(np.float32, copy=False)
        if not np.isfinite(image).all():
            raise UnreadableImage("image contains NaN or infinite values")
    return image


def load_image(path: str | Path) -> np.ndarray:
    """Read a PNG/TIFF (any OpenCV format) unchanged and return it as a mono array.

    Raises :class:`UnreadableImage` naming ``path`` when the file is missing or can't be decoded.
    """
    name = str(path)
    if not Path(path).is_file():
        raise UnreadableImage("no such file", path=name)
    image = cv2.imread(name, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise UnreadableImage("not an image OpenCV can decode (corrupt or unsupported format)", path=name)
    return as_mono(image, source=name)


def saturation_level(image: np.ndarray, bit_depth: int | None = None) -> float | None:
    """The value (DN) a saturated pixel of ``image`` reads, or None when it can't be known.

    uint8 -> 255. uint16 -> ``2**bit_depth - 1`` if given, else the smallest of 8/10/12/14/16
    bits that holds the image's maximum: a frame can only reach its true full scale by
    saturating, and then the maximum *is* that full scale. Float images are taken to be
    scaled to [0, 1] when their maximum is at most 1; otherwise the level is unknown.
    """
    if bit_depth is not None:
        return float((1 << bit_depth) - 1)
    if image.dtype == np.uint8:
        return 255.0
    peak = float(image.max())
    if image.dtype == np.uint16:
        for bits in _UINT16_BIT_DEPTHS:
            if peak <= (1 << bits) - 1:
                return float((1 << bits) - 1)
    if np.issubdtype(image.dtype, np.floating) and peak <= 1.0:
        return 1.0
    return None
