"""Numerical tolerances of the test suite, in one place.

Noise-free solvers must reach near machine precision; the numbers below are
a few hundred ulps of the quantities involved, not loosened to pass.
"""

ROUNDTRIP_PX = 1e-6  # pixel -> ray -> pixel, issue #2 (strong distortion)
ROT_EXACT = 1e-12  # rotation conversions, radians
POSE_EXACT_M = 1e-9  # noise-free pose recovery, metres
POSE_EXACT_RAD = 1e-9  # noise-free pose recovery, radians
JACOBIAN_REL = 1e-5  # analytic vs central finite differences, relative
SIM_CENTROID_PX = 0.01  # centroid of a rendered isolated noise-free spot vs its centre (sim brief)
SIM_IMAGE_CENTROID_PX = 0.1  # centroid of a simulated LED in a default (noisy) image vs truth (issue #2)
SIM_MOCAP_M = 0.002  # simulated mocap composed with the true fixed transforms vs ground truth:
SIM_MOCAP_RAD = 0.005  #   noise 0.2 mm / 0.05 deg per axis plus 6-decimal rounding, far below this
SIM_MOCAP_EXACT_M = 1e-4  # noise-free simulated mocap vs ground truth: 6 decimals in the file, x 5 m lever
SIM_MOCAP_EXACT_RAD = 1e-5
MINIMAL_RESIDUAL = 1e-10  # noise-free minimal solutions in their measurement equations, m and rad (issue #7)

# mutual-bearing solver (issue #3)
CLOSED_FORM_EXACT = 1e-11  # exact closed form, noise-free, 3.5-30 m: metres and radians (~1e3 eps * range)
CONSTRAINT_EXACT = 1e-12  # every returned candidate satisfies its defining equations (radians, unit rays)
GRADIENT_AT_TRUTH = 1e-9  # |J^T r| at the truth, relative to |J| (noise-free, weighted residuals)
NEES_SIGMAS = 5.0  # mean normalised estimation error squared within this many of its std
# evaluation against mocap (issue #6)
EVAL_INTERP_M = 1e-4  # slerp/linear interpolation of a smooth 100 Hz mocap path vs the truth (~1e-5 here)
EVAL_INTERP_RAD = 1e-4
EVAL_STD_FACTOR = 5.0  # fitted alignment vs truth, in the fit's own standard deviations, per component
EVAL_SE_FACTOR = 4.0  # reported mean error vs the injected noise's expected mean, in standard errors
EVAL_TIME_OFFSET_S = 0.002  # refined clock offset vs truth (a quarter of a 120 Hz mocap interval)
EVAL_SOLVER_AGREE = 1e-6  # our Huber LM vs scipy least_squares(loss="huber") optimum, rad and m
# camera calibration from board images (issue #8)
CALIB_INTRINSICS_REL = 3e-3  # recovered fx, fy, cx, cy vs the simulating camera, relative (acceptance criterion)
CALIB_RMS_PX = 0.2  # reprojection RMS on simulated views (acceptance criterion; measured ~0.03)
CALIB_CORNER_RMS_PX = 0.1  # refined checkerboard corners vs the rendered truth (measured 0.03-0.06)
CALIB_STD_MATCH_REL = 1e-4  # our Jacobian standard deviations vs cv2.calibrateCameraExtended (float32 inputs)
CALIB_STD_FACTOR = 5.0  # recovered intrinsics vs truth, in the fit's own standard deviations
BOX_FILTER_EXACT = 1e-12  # closed-form box filter of the checker vs numerical integration
# LED detection (issue 4)
CENTROID_MEAN_PX = 0.05  # paper-like spots: mean centroid error against the true projection (issue target)
CENTROID_P95_PX = 0.15  # paper-like spots: 95th percentile (issue target)
NOISEFREE_CENTROID_PX = 2e-3  # windowed centroid of an isolated noise-free spot, sigma >= 0.8 px (aliasing)
CENTROID_CHI2_MEAN = (1.6, 2.5)  # mean of e^T C^-1 e over ~800 spots (2 dof: 2 +- 0.1 std), covariance check
TOPHAT_TRUNCATION_PX = 6e-3  # plain weighted centroid of a noise-free spot: truncation of its window at 3 sigma
CALIB_NOISE_FREE_PX = 1e-4  # noise-free views: reprojection RMS where OpenCV's LM stops (measured 4e-6 px)
CALIB_NOISE_FREE_REL = 1e-6  #   and the intrinsics, relative
SINGLE_SPOT_PX = 0.1  # one noisy paper-like spot (8/12/16 bit, colour) vs its centre: ~5 sigma of its error
SLOPE_BIAS_PX = 0.015  # plane background on a 0.3 grey-level/px ramp: residual bias (constant model: ~0.07)
CLIPPED_CENTROID_MEAN_PX = 0.05  # clipped LED plateaus (issue 19): the issue #2 mean target, on the footprint
CLIPPED_CENTROID_MAX_PX = 0.1  #   and no spot beyond twice it
CLIPPED_CHI2_MEAN = (1.0, 3.5)  # mean e^T C^-1 e over 40 clipped spots (2 dof: std of the mean 0.3)
STREAK_CENTROID_MAX_PX = 0.25  # a 6-16 px motion streak: its light spread over 3-10 times the pixels
RIGHT_LED_PX = 1.0  # a chosen LED is "right" when within this of the true projection of the right LED
