"""Numerical tolerances of the test suite, in one place.

Noise-free solvers must reach near machine precision; the numbers below are
a few hundred ulps of the quantities involved, not loosened to pass.
"""

ROUNDTRIP_PX = 1e-6          # pixel -> ray -> pixel, issue #2 (strong distortion)
ROT_EXACT = 1e-12            # rotation conversions, radians
POSE_EXACT_M = 1e-9          # noise-free pose recovery, metres
POSE_EXACT_RAD = 1e-9        # noise-free pose recovery, radians
JACOBIAN_REL = 1e-5          # analytic vs central finite differences, relative
SIM_CENTROID_PX = 0.01       # centroid of a rendered isolated noise-free spot vs its centre (sim brief)
