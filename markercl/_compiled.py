"""The one switch of markercl's compiled kernels (numba, the optional ``fast`` extra).

The kernels: the one-pose closed form (:mod:`markercl.solver._closed_numba`) and refinement
(:mod:`markercl.solver._refine_numba`), the rays of a few pixels
(:mod:`markercl._camera_numba`), detection's window pass and grey statistics
(:mod:`markercl.detect._window_numba`). Each has Python code beside it, its reference in the tests;
each is used where numba is installed, ``MARKERCL_NUMBA`` is not ``0`` and :func:`set_compiled`
has not switched them off. Batch runs choose by their length (:func:`batch_choice`). Each layer
loads its kernels with :func:`load_kernel`. This module imports no other part of markercl: the
layers that use it (camera, detection, solver) all sit above it.
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Callable
from types import ModuleType

_USE_COMPILED: list = [None]  # set_compiled's choice: None (the default), True, False


def set_compiled(use: bool | None) -> bool | None:
    """Whether markercl's compiled kernels run (module docstring): ``True`` (when numba is installed),
    ``False`` (the Python code: the closed form's and the rays' numbers bit for bit, the window pass's
    and the refinement's to rounding), ``None`` (the default: compiled when numba is installed).
    Returns the previous choice. A short batch run chooses ``False``: numba's import costs more than
    it saves there (:func:`markercl.frameloop.run_frames`)."""
    old = _USE_COMPILED[0]
    _USE_COMPILED[0] = use
    return old


def switched_off() -> bool:
    """:func:`set_compiled` chose the Python code."""
    return _USE_COMPILED[0] is False


#: frame pairs per process from which a batch run uses the compiled kernels: numba's import and the
#: kernels' load (0.8-1.2 s per process, measured at load 2) against 0.6-1.4 ms saved per frame pair
#: (scripts/bench_solve.py's paired compiled_latency_speedup); break-even at 700-2000 pairs
COMPILED_MIN_FRAMES = 2000


def batch_choice(frames_per_process: float) -> bool | None:
    """:func:`set_compiled`'s choice for a batch run of ``frames_per_process`` frame pairs per process:
    ``MARKERCL_NUMBA=1`` compiled, ``0`` not; otherwise compiled from ``COMPILED_MIN_FRAMES`` pairs."""
    env = os.environ.get("MARKERCL_NUMBA")
    if env == "1":
        return True
    if env == "0":
        return False
    return None if frames_per_process >= COMPILED_MIN_FRAMES else False


def load_kernel(module: str, smoke: Callable[[ModuleType], object], what: str, instead: str) -> ModuleType | None:
    """The compiled kernels' module ``module`` (e.g. ``"markercl._camera_numba"``) when numba is
    installed and ``MARKERCL_NUMBA`` is not ``0``, after ``smoke(module)`` has compiled (or loaded
    from numba's cache) every version the frames need; else None, with one warning naming ``what``
    and ``instead`` when numba is there but cannot compile (a numba that cannot must not fail every
    frame). Each caller keeps the answer (``functools.cache``): numba's import, a few tenths of a
    second, is paid at the first use, not by a command that never needs the kernels."""
    if os.environ.get("MARKERCL_NUMBA", "1") == "0":
        return None
    try:
        mod = importlib.import_module(module)
    except ImportError:
        return None
    try:
        smoke(mod)
    except Exception as exc:  # any failure of the compiler: the Python code, said once
        warnings.warn(f"markercl: {what} is not available ({exc!r}); using {instead}", stacklevel=4)
        return None
    return mod
