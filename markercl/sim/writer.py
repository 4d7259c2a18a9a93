"""Image files for simulated datasets: PNG and PNM encoders in numpy + zlib.

The simulator writes its own PNG and PNM images so that a seed gives
byte-identical files whatever the image library's version (JPEG files, for
``--jpeg-quality``, are the bytes of OpenCV's libjpeg, written by
:func:`markercl.sim.render.compress_jpeg` as cameras write them). Both encoders take ``uint8`` or ``uint16``
arrays, grey ``(H, W)`` or BGR ``(H, W, 3)`` (OpenCV's channel order; PNG and
PPM store RGB, so the channels are swapped on the way out and
``cv2.imread`` gives the BGR array back).

PNG: colour type 0 (grey) or 2 (RGB), bit depth 8 or 16, one IDAT chunk,
per-row adaptive filtering (the libpng heuristic: the filter with the
smallest sum of absolute signed bytes), deflate with ``Z_RLE``.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from markercl.io.files import atomic_write_bytes

__all__ = ["encode_png", "encode_pnm", "write_image", "image_extension"]


def _check(img: np.ndarray) -> tuple[np.ndarray, int, int]:
    img = np.asarray(img)
    if img.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"images must be uint8 or uint16, got {img.dtype}")
    if img.ndim == 2:
        ch = 1
    elif img.ndim == 3 and img.shape[2] == 3:
        ch = 3
        img = img[:, :, ::-1]  # BGR -> RGB
    else:
        raise ValueError(f"images must be (H, W) or (H, W, 3), got {img.shape}")
    return np.ascontiguousarray(img), ch, 8 if img.dtype == np.uint8 else 16


def _raw_rows(img: np.ndarray, bits: int) -> np.ndarray:
    """``(H, stride)`` uint8 rows, big-endian samples."""
    h = img.shape[0]
    data = img.astype(">u2") if bits == 16 else img
    return np.frombuffer(data.tobytes(), dtype=np.uint8).reshape(h, -1)


def _filter_rows(x: np.ndarray, bpp: int) -> bytes:
    """PNG filtering with per-row choice among None, Sub, Up, Average, Paeth."""
    x16 = x.astype(np.int16)
    left = np.zeros_like(x16)
    left[:, bpp:] = x16[:, :-bpp]
    up = np.zeros_like(x16)
    up[1:] = x16[:-1]
    upleft = np.zeros_like(x16)
    upleft[1:, bpp:] = x16[:-1, :-bpp]
    p = left + up - upleft
    pa, pb, pc = np.abs(p - left), np.abs(p - up), np.abs(p - upleft)
    paeth = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, upleft))
    cands = np.stack([x16, x16 - left, x16 - up, x16 - ((left + up) >> 1), x16 - paeth]) & 0xFF
    cost = np.abs(cands.astype(np.uint8).view(np.int8).astype(np.int32)).sum(axis=2)  # (5, H)
    choice = np.argmin(cost, axis=0)
    rows = cands[choice, np.arange(x.shape[0])].astype(np.uint8)
    out = np.concatenate([choice.astype(np.uint8)[:, None], rows], axis=1)
    return out.tobytes()


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def encode_png(img: np.ndarray, level: int = 9) -> bytes:
    """PNG bytes of a ``uint8``/``uint16`` grey or BGR image.

    Deflate uses the run-length strategy (``Z_RLE``): on sensor-noise images
    it is both ~20x faster and ~10 % smaller than the default strategy
    (measured on a 1600x1200 frame with 1.5 grey levels of noise).
    """
    img, ch, bits = _check(img)
    h, w = img.shape[:2]
    rows = _raw_rows(img, bits)
    bpp = ch * bits // 8
    ihdr = struct.pack(">IIBBBBB", w, h, bits, 0 if ch == 1 else 2, 0, 0, 0)
    z = zlib.compressobj(level, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
    idat = z.compress(_filter_rows(rows, bpp)) + z.flush()
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def encode_pnm(img: np.ndarray) -> bytes:
    """Binary PGM (grey, ``P5``) or PPM (colour, ``P6``) bytes; 16-bit samples big-endian."""
    img, ch, bits = _check(img)
    h, w = img.shape[:2]
    header = f"{'P5' if ch == 1 else 'P6'}\n{w} {h}\n{255 if bits == 8 else 65535}\n".encode("ascii")
    return header + _raw_rows(img, bits).tobytes()


def image_extension(fmt: str, color: bool) -> str:
    """``.png``, ``.pgm``, ``.ppm`` or ``.jpg`` (the simulator writes JPEG bytes itself)."""
    if fmt == "png":
        return ".png"
    if fmt == "jpg":
        return ".jpg"
    if fmt == "pnm":
        return ".ppm" if color else ".pgm"
    raise ValueError(f"unknown image format {fmt!r}; expected png or pnm")


def write_image(path: str | os.PathLike, img: np.ndarray) -> Path:
    """Write ``img`` as PNG or PNM by the file's extension, atomically."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".png":
        data = encode_png(img)
    elif ext in (".pgm", ".ppm", ".pnm"):
        if (ext == ".pgm") != (np.ndim(img) == 2) and ext != ".pnm":
            raise ValueError(f"{p.name}: .pgm is for grey images, .ppm for colour ones")
        data = encode_pnm(img)
    else:
        raise ValueError(f"{p.name}: the simulator writes .png, .pgm or .ppm")
    return atomic_write_bytes(p, data, fsync=False)
