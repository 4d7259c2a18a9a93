"""Where detection finds its compiled kernels (:mod:`markercl.detect._window_numba`, the ``fast`` extra).

:func:`load` imports and compiles them once (or loads them from numba's cache); :func:`active` is
what the stages call: the kernels, or None when numba is missing, ``MARKERCL_NUMBA=0``, or the
compiled kernels are switched off (:func:`markercl._compiled.set_compiled`, the one switch
of markercl's compiled code). A stage with None runs its Python code, the reference.
"""

from __future__ import annotations

import functools
import os
from types import ModuleType

import numpy as np

from markercl import _compiled as _switch


@functools.cache
def load() -> ModuleType | None:
    """:mod:`markercl.detect._window_numba` when numba is installed and ``MARKERCL_NUMBA`` is not ``0``,
    compiled for 8- and 16-bit images, writable or read-only; else None (and one warning when numba is there but cannot
    compile). Imported at the first call: numba's import costs a few tenths of a second; the first call
    after installation compiles the kernels (10-30 s), later ones load them from numba's cache."""
    if os.environ.get("MARKERCL_NUMBA", "1") == "0":
        return None
    try:
        from markercl.detect import _window_numba
    except ImportError:
        return None
    try:
        # every version a frame can need, compiled here rather than in the middle of a run: 8 and 16
        # bits, writable and read-only (np.frombuffer, a camera driver's buffer: numba types those apart)
        p = np.zeros(_window_numba.N_PARAMS)
        for dtype in (np.uint8, np.uint16):
            for writeable in (True, False):
                z = np.zeros((4, 4), dtype=dtype)
                z.flags.writeable = writeable
                _window_numba.segment_window(z, 0, 0, 4, 4, 0, 2, 0, 2, 0.5, p)
        for writeable in (True, False):  # the sampled rows: a strided view, or the whole (small) frame
            z = np.zeros((8, 12), dtype=np.uint8)
            z.flags.writeable = writeable
            _window_numba.grey_u8_levels(z[::2], 4)
            _window_numba.grey_u8_levels(z, 4)
    except Exception as exc:  # any failure of the compiler: the Python code, said once
        import warnings

        warnings.warn(
            f"markercl: the compiled detection kernels are not available ({exc!r}); using the Python code",
            stacklevel=3,
        )
        return None
    return _window_numba


def active() -> ModuleType | None:
    """The compiled kernels if they are to be used, else None (module docstring)."""
    if _switch.switched_off():
        return None
    return load()
