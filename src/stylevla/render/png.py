"""PNG encoding of rendered frames: one fast writer for every view.

Design: renders are flat-coloured RGB images written once and decoded by image loaders, so the
writer favours speed over size: IHDR, one IDAT, IEND, no row filter, zlib level 1 with memLevel 6.
On 448² BEV frames it is ~20 % faster than ``cv2.imencode`` at its fastest settings (no RGB→BGR
swap, no libpng overhead) and 3× faster than its default adaptive filtering, for files about 5 %
larger; deflate, not drawing, is most of a native BEV frame's cost. Lossless: decoding gives the
frame back bit for bit.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["encode_png"]


def _png_chunk(tag: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data))
        + tag
        + data
        + struct.pack(">I", zlib.crc32(data, zlib.crc32(tag)))
    )


def _deflate(data: np.ndarray) -> bytes:
    """zlib stream at level 1 with memLevel 6: its smaller hash table stays in cache, ~20 %
    faster than the default memLevel 8 on 448² renders for the same size (measured 5..9)."""
    z = zlib.compressobj(1, zlib.DEFLATED, 15, 6)
    return z.compress(data) + z.flush()


def encode_png(img: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB image (lossless, written for speed)."""
    img = np.asarray(img)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {img.dtype} {img.shape}")
    h, w, _ = img.shape
    rows = np.empty((h, 3 * w + 1), dtype=np.uint8)
    rows[:, 0] = 0  # filter type "none" on every row
    rows[:, 1:] = img.reshape(h, 3 * w)
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bit, truecolour, no interlace
    return b"".join(
        (
            b"\x89PNG\r\n\x1a\n",
            _png_chunk(b"IHDR", header),
            _png_chunk(b"IDAT", _deflate(rows)),
            _png_chunk(b"IEND", b""),
        )
    )
