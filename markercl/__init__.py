"""markercl: 6-DoF relative pose of two mutually observing camera + LED rigs.

The frames, units and pose conventions used everywhere in this package are
written out once, in ``docs/conventions.md``.
"""

__version__ = "0.1.0"

from markercl.errors import MarkerclError  # noqa: E402

__all__ = ["__version__", "MarkerclError"]
