"""What a figure file written by hydrahil must be: a real PNG with something drawn in it."""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def assert_drawn_png(path: str | Path, min_bytes: int = 10_000, min_side_px: int = 200) -> tuple[int, int]:
    """Assert ``path`` is a PNG of at least ``min_side_px`` a side, ``min_bytes`` long, not blank.

    Returns its ``(width, height)`` in pixels.
    """
    import matplotlib.image

    data = Path(path).read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path}: not a PNG"
    assert data[12:16] == b"IHDR", f"{path}: no IHDR chunk first"
    width, height = struct.unpack(">II", data[16:24])
    assert min(width, height) >= min_side_px, (width, height)
    assert len(data) >= min_bytes, f"{path}: {len(data)} bytes"
    pixels = matplotlib.image.imread(str(path))
    assert pixels.shape[:2] == (height, width)
    # Something drawn: many distinct colours, and not a single flat one.
    colours = np.unique(pixels.reshape(-1, pixels.shape[-1]).round(2), axis=0)
    assert len(colours) > 20, f"{path}: {len(colours)} distinct colours"
    return width, height
