"""Where detection finds its compiled kernels (:mod:`markercl.detect._window_numba`, the ``fast`` extra).

:func:`load` imports and compiles them once (or loads them from numba's cache); :func:`active` is
what the stages call: the kernels, or None when numba is missing, ``MARKERCL_NUMBA=0``, or the
compiled kernels are switched off (:func:`markercl._compiled.set_compiled`, the one switch
of markercl's compiled code). A stage with None runs its Python code, the reference.
"""

from __future__ import annotations

import functools
from types import ModuleType

import numpy as np

from markercl import _compiled as _switch


def _smoke(k) -> None:
    """Compile every version a frame can need, here rather than in the middle of a run: 8 and 16 bits,
    writable and read-only (np.frombuffer, a camera driver's buffer: numba types those apart), the
    sampled rows as a strided view or as the whole (small) frame."""
    p = np.zeros(k.N_PARAMS)
    for dtype in (np.uint8, np.uint16):
        for writeable in (True, False):
            z = np.zeros((4, 4), dtype=dtype)
            z.flags.writeable = writeable
            k.segment_window(z, 0, 0, 4, 4, 0, 2, 0, 2, 0.5, p)
    for writeable in (True, False):
        z = np.zeros((8, 12), dtype=np.uint8)
        z.flags.writeable = writeable
        k.grey_u8_levels(z[::2], 4)
        k.grey_u8_levels(z, 4)


@functools.cache
def load() -> ModuleType | None:
    """:mod:`markercl.detect._window_numba`, compiled for every frame it takes, or None
    (:func:`markercl._compiled.load_kernel`). The first call after installation compiles the kernels
    (about a minute with the rest), later ones load them from numba's cache."""
    return _switch.load_kernel(
        "markercl.detect._window_numba", _smoke, "the compiled detection code", "the Python code"
    )


def active() -> ModuleType | None:
    """The compiled kernels if they are to be used, else None (module docstring)."""
    if _switch.switched_off():
        return None
    return load()
