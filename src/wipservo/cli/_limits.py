"""Size limits checked before anything is allocated (one place, documented).

==========================  ===================  ======================================
what                        limit                where
==========================  ===================  ======================================
runs of a study             10^7                 ``study --runs``, ``[study] n_runs``
grid points of a sweep      10^6 (each axis too)  ``sweep --grid``
runs of a sweep             10^7                 ``--grid`` x ``--runs-per-point``
images per cell             10^5                 ``characterize --samples``
animation frames            ``max_frames`` 1000  ``animate --speed`` / ``--fps``
image pixels                50 Mpx               ``detect IMAGE``; override with
                                                 ``$WIPSERVO_MAX_IMAGE_PIXELS``
==========================  ===================  ======================================

An image's width and height are read from its header (PIL reads only the header on
open) before it is decoded: a 1 MB PNG can hold 30000 x 30000 px (a decompression bomb
that needs gigabytes).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from ..errors import InputError

__all__ = ["MAX_RUNS", "MAX_SAMPLES", "MAX_IMAGE_PIXELS", "max_image_pixels",
           "check_image_size", "check_cap"]

MAX_RUNS = 10**7
MAX_SAMPLES = 10**5
#: Default pixel limit of an input image (``$WIPSERVO_MAX_IMAGE_PIXELS`` overrides it).
MAX_IMAGE_PIXELS = 50_000_000


def check_cap(flag: str, value: int, cap: int, what: str) -> None:
    """:class:`~wipservo.errors.InputError` naming ``flag``, ``value`` and ``cap`` when
    ``value > cap``."""
    if value > cap:
        raise InputError(f"{flag} {value}: more than the cap of {cap:,} {what}; allowed: "
                         f"1 .. {cap}".replace(",", " "))


def max_image_pixels() -> int:
    """The pixel limit: ``$WIPSERVO_MAX_IMAGE_PIXELS`` if set (a positive integer)."""
    raw = os.environ.get("WIPSERVO_MAX_IMAGE_PIXELS")
    if raw is None or not raw.strip():
        return MAX_IMAGE_PIXELS
    try:
        v = int(float(raw))
    except ValueError:
        v = 0
    if v <= 0:
        raise InputError(f"WIPSERVO_MAX_IMAGE_PIXELS = {raw!r}: expected a positive "
                         "integer (pixels)")
    return v


def check_image_size(path: str | Path, what: str = "IMAGE") -> None:
    """Refuse an image whose header gives more pixels than :func:`max_image_pixels`.

    Formats PIL cannot identify pass (the decoder then decides).
    """
    from PIL import Image, UnidentifiedImageError

    limit = max_image_pixels()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            old = Image.MAX_IMAGE_PIXELS
            Image.MAX_IMAGE_PIXELS = None  # the check is ours (and honours the override)
            try:
                with Image.open(path) as im:
                    w, h = im.size
            finally:
                Image.MAX_IMAGE_PIXELS = old
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        return
    if w * h > limit:
        raise InputError(f"{what} {str(path)!r}: {w} x {h} px ({w * h / 1e6:.0f} Mpx) "
                         f"exceeds the limit of {limit / 1e6:g} Mpx (decoding would need "
                         f"about {w * h * 3 / 2**30:.1f} GiB); allowed: a smaller image, or "
                         "raise WIPSERVO_MAX_IMAGE_PIXELS")
