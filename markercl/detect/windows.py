"""Where to look: the whole-frame pass and the windows around the bright pixels.

The second stage of :func:`markercl.detect.detect_blobs`. One read of the
frame gives the maximum of each band of ``block`` rows (a numpy reduction
along contiguous memory, no writes) and, with the image statistics
(:mod:`markercl.detect.stats`), the bands above the threshold
(:func:`_bright_bands`). Then either

* few bright bands (LEDs on a dark background): each run of consecutive
  bright bands is cut at its dark columns into disjoint windows, each holding
  whole components (:func:`_band_windows`); or
* many (a bright scene, big lights): the frame's ``block x block`` blocks
  above the threshold (:func:`bright_blocks`, equal to
  ``block_max(image) > threshold``) are grouped, 8-connected, into windows
  (:func:`_block_windows`).

Both give the same blobs.
"""

from __future__ import annotations

import numpy as np

from markercl.detect.config import DetectorConfig
from markercl.detect.stats import ImageStats, image_statistics

__all__ = ["block_max", "bright_blocks", "GATHER_BANDS_FRACTION"]


def _row_block_max(image: np.ndarray, block: int) -> np.ndarray:
    """Maximum over groups of ``block`` rows, ``(ceil(H/b), W*C)`` (a colour image's channels side by side).

    ``block - 1`` ``cv2.max`` calls on strided row views of the image (no
    copies) into one small accumulator: one read of the frame and a write of
    ``1/block`` of it.
    """
    import cv2

    H = image.shape[0]
    img2 = image.reshape(H, -1)
    k = block
    Hf = (H // k) * k
    rows = []
    if Hf:
        m = cv2.max(img2[0:Hf:k], img2[1:Hf:k]) if k > 1 else img2[0:Hf].copy()
        for j in range(2, k):
            cv2.max(m, img2[j:Hf:k], dst=m)
        rows.append(m)
    if Hf < H:
        rows.append(img2[Hf:].max(axis=0, keepdims=True))
    return rows[0] if len(rows) == 1 else np.concatenate(rows, axis=0)


def block_max(image: np.ndarray, block: int) -> np.ndarray:
    """Maximum over ``block x block`` tiles of a 2-D image, ``(ceil(H/b), ceil(W/b))``.

    A colour image ``(H, W, 3)`` gives the maximum over the tile's pixels and
    channels. The row groups by :func:`_row_block_max`, then the same on the
    transposed result. (:func:`~markercl.detect.detect_blobs` does not need the maxima, only
    which blocks exceed its threshold: :func:`bright_blocks`, which is
    cheaper.)

    Args:
        image: ``(H, W)`` or ``(H, W, 3)``, any numeric type.
        block: tile side, pixels.

    Returns:
        ``(ceil(H/block), ceil(W/block))`` maxima, the image's type.
    """
    import cv2

    C = image.shape[2] if image.ndim == 3 else 1
    W = image.shape[1]
    cb = block * C
    r = _row_block_max(image, block)  # (ceil(H/k), W*C)
    t = cv2.transpose(np.ascontiguousarray(r))  # (W*C, ceil(H/k))
    n = W * C
    nf = (n // cb) * cb
    cols = []
    if nf and cb > 1 and cb & (cb - 1) == 0:
        # a power of two (grey images): halve pairs of neighbouring rows log2(cb) times, each pass one
        # cv2.max over two halves of a reshaped, contiguous view (fewer, longer calls than cb - 1 strided ones)
        h = t.shape[1]
        m = t[0:nf]
        g = 1
        while g < cb:
            m = np.ascontiguousarray(m).reshape(-1, 2 * h)
            m = cv2.max(m[:, :h], m[:, h:])
            g *= 2
        cols.append(m)
    elif nf:
        m = cv2.max(t[0:nf:cb], t[1:nf:cb]) if cb > 1 else t[0:nf].copy()
        for j in range(2, cb):
            cv2.max(m, t[j:nf:cb], dst=m)
        cols.append(m)
    if nf < n:
        cols.append(t[nf:].max(axis=0, keepdims=True))
    c = cols[0] if len(cols) == 1 else np.concatenate(cols, axis=0)  # (ceil(W/k), ceil(H/k))
    return cv2.transpose(c)


def _block_any(mask: np.ndarray, rows: int, group: int) -> np.ndarray:
    """``(R, ceil(n/group))`` bool: whether any byte of each block of ``rows`` consecutive rows and
    ``group`` consecutive bytes of the ``(R * rows, n)`` uint8 ``mask`` is set (bytes read as words)."""
    Rk, n = mask.shape
    nbg = -(-n // group)
    if nbg * group != n or not mask.flags.c_contiguous:
        padded = np.zeros((Rk, nbg * group), dtype=np.uint8)
        padded[:, :n] = mask
        mask = padded
    if group == 8:  # grey images, 8 x 8 blocks: one 64-bit word per block row
        return mask.view(np.uint64).reshape(Rk // rows, rows, nbg).max(axis=1) != 0
    size = 8 if group % 8 == 0 else 4 if group % 4 == 0 else 2 if group % 2 == 0 else 1
    words = mask.view(f"u{size}").reshape(Rk // rows, rows, nbg, group // size)
    return words.max(axis=(1, 3)) != 0


# above this fraction of bright bands (a bright scene, big lights) the frame's bright blocks are found
# from the row-group maxima of the whole frame, and detection groups them into windows; below it only the
# bright bands are read again
GATHER_BANDS_FRACTION = 0.25


def _bright_bands(image: np.ndarray, config: DetectorConfig) -> tuple[ImageStats, list[int], np.ndarray]:
    """The image statistics, the bands of ``config.block`` rows holding a pixel above the threshold
    (sorted indices), and the image as ``(H, W*C)`` rows: the maximum of each band by one numpy
    reduction along contiguous rows (one read of the frame, no writes)."""
    k = int(config.block)
    H = image.shape[0]
    flat = image.reshape(H, -1)  # (H, W*C): a view, also of a region of interest
    n = flat.shape[1]
    Hf = (H // k) * k
    if flat.flags.c_contiguous:  # bands as rows of a reshaped view: long contiguous reductions
        band_max = flat[:Hf].reshape(Hf // k, k * n).max(axis=1)
    else:
        band_max = flat[:Hf].max(axis=1).reshape(Hf // k, k).max(axis=1)
    if Hf < H:
        band_max = np.append(band_max, flat[Hf:].max())
    stats = image_statistics(image, config, image_max=float(np.maximum.reduce(band_max)))
    # the bright bands by one comparison, in float64 (a numpy scalar: a float32 image's levels are not
    # compared in float32, NEP 50), as exact as Python's comparison of the levels with the threshold
    return stats, (band_max > np.float64(stats.threshold)).nonzero()[0].tolist(), flat


def _many_bands(
    bands: list, image: np.ndarray, config: DetectorConfig, fraction: float = GATHER_BANDS_FRACTION
) -> bool:
    """More than ``fraction`` of the bands are bright (a bright scene, big lights)."""
    return len(bands) > fraction * -(-image.shape[0] // int(config.block))


def bright_blocks(image: np.ndarray, config: DetectorConfig = DetectorConfig()) -> tuple[np.ndarray, ImageStats]:
    """The whole-frame pass of :func:`~markercl.detect.detect_blobs`: the image statistics and the blocks of
    ``config.block x config.block`` pixels (a colour image: over its channels too) holding a pixel above
    the threshold, ``(ceil(H/b), ceil(W/b))`` uint8 (1 where bright).

    Equal to ``block_max(image, b) > threshold``, computed with one read of the frame: the maximum of
    each band of ``b`` rows (:func:`_bright_bands`); only the bands above the threshold (a few, for
    LEDs on a dark background) are read again, gathered, thresholded, and their blocks tested for a
    set byte. Where many bands are bright the row-group maxima of the whole frame are thresholded
    instead (:func:`_row_block_max`). (:func:`~markercl.detect.detect_blobs` uses the blocks only in that case; with
    few bright bands it cuts them into windows directly.)

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` image.
        config: the detection options (``block`` and the threshold's).

    Returns:
        ``(blocks, stats)``: the bright blocks and the :class:`ImageStats`.
    """
    import cv2

    k = int(config.block)
    H = image.shape[0]
    C = image.shape[2] if image.ndim == 3 else 1
    stats, bands, flat = _bright_bands(image, config)
    thr = stats.threshold
    n, g = flat.shape[1], k * C
    if _many_bands(bands, image, config):
        return _frame_blocks(image, thr, k), stats
    cm = np.zeros((-(-H // k), -(-n // g)), dtype=np.uint8)
    if bands:
        # the bands' rows, a partial last band padded with copies of its last row (the maximum is the same)
        rows = flat[[min(b * k + j, H - 1) for b in bands for j in range(k)]]
        cm[bands] = _block_any(cv2.compare(rows, thr, cv2.CMP_GT), k, g)
    return cm, stats


def _frame_blocks(image: np.ndarray, thr: float, k: int) -> np.ndarray:
    """``(ceil(H/k), ceil(W/k))`` uint8: the ``k x k`` blocks of the whole frame with a pixel above ``thr``."""
    import cv2

    C = image.shape[2] if image.ndim == 3 else 1
    return _block_any(cv2.compare(_row_block_max(image, k), thr, cv2.CMP_GT), 1, k * C).view(np.uint8)


def _block_windows(image: np.ndarray, thr: float, k: int) -> list[tuple]:
    """Windows ``(y0, y1, x0, x1, extent, owner)`` of the 8-connected groups of the frame's bright
    blocks (:func:`_frame_blocks`): each group's block rectangle, the least extent of its bright
    pixels (px), and ``owner = (glab, g, gr0, gc0)`` for
    :func:`~markercl.detect.segment._segment_window` where windows of other groups may overlap it
    (``None`` for a single block or a full rectangle)."""
    import cv2

    H, W = image.shape[:2]
    cm = _frame_blocks(image, thr, k)
    gc0, gr0, gw, gh = cv2.boundingRect(cv2.findNonZero(cm))
    _, glab, gst, _ = cv2.connectedComponentsWithStats(cm[gr0 : gr0 + gh, gc0 : gc0 + gw], connectivity=8)
    out = []
    for g in range(1, gst.shape[0]):
        left_g, top_g, w_g, h_g, ncell = gst[g].tolist()
        c0, r0 = gc0 + left_g, gr0 + top_g
        c1, r1 = c0 + w_g - 1, r0 + h_g - 1
        extent = max((r1 - r0 - 1) * k + 2, (c1 - c0 - 1) * k + 2)
        owner = None if ncell == 1 or w_g * h_g == ncell else (glab, g, gr0, gc0)
        out.append((r0 * k, min((r1 + 1) * k, H), c0 * k, min((c1 + 1) * k, W), extent, owner))
    return out


def _band_windows(flat: np.ndarray, bands: list, thr: float, k: int, C: int) -> list[tuple]:
    """Windows ``(y0, y1, x0, x1, extent, None)`` holding every pixel above ``thr``, each connected
    component whole and in one window: for each run of consecutive bright bands, the runs of
    consecutive columns with a pixel above ``thr`` in those rows (``extent``: the least extent of
    their bright pixels, px). ``flat`` is the image as ``(H, W*C)`` rows."""
    H = flat.shape[0]
    runs, start = [], bands[0]
    for a, b in zip(bands, bands[1:] + [None]):
        if b != a + 1:
            runs.append((start, a))
            start = b
    out = []
    for b0, b1 in runs:
        y0, y1 = b0 * k, min((b1 + 1) * k, H)
        col = flat[y0:y1].max(axis=0)
        if C > 1:
            col = col.reshape(-1, C).max(axis=1)
        cols = (col > thr).nonzero()[0].tolist()
        if not cols:
            continue
        rows = (b1 - b0 - 1) * k + 2  # the bright pixels span at least this many rows of the bands
        x0 = prev = cols[0]
        for c in cols[1:] + [None]:
            if c != prev + 1:
                out.append((y0, y1, x0, prev + 1, max(rows, prev + 1 - x0), None))
                x0 = c
            prev = c
    return out
