"""Random, seeded mutual-observation problems for tests, studies and benchmarks.

PoseLib's way of testing solvers: draw a ground-truth configuration, make
the observations it implies, and check that the solver returns the truth.
Nothing here reads files or depends on the image simulator.

Convention (``docs/conventions.md``): poses ``(R_ab, t_ab)`` of B in A; rig
frames are OpenCV camera frames; rays are unit vectors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from markercl.geometry import normalize, rotation_about_axis
from markercl.solver.rigs import RigGeometry

if TYPE_CHECKING:
    from markercl.camera import Camera
    from markercl.rig import Rig

__all__ = [
    "MutualProblem",
    "random_rigs",
    "random_poses",
    "observe",
    "random_problems",
    "cap_directions",
    "project",
    "in_image",
    "take",
    "visible_problems",
    "c905_like_camera",
]


@dataclass(frozen=True, eq=False)
class MutualProblem:
    """Ground truth and its noise-free observations.

    ``R_ab`` (N, 3, 3), ``t_ab`` (N, 3); ``rays_a`` (N, 2, 3) A's rays to
    [B's L, B's R]; ``rays_b`` (N, 2, 3) B's rays to [A's L, A's R];
    ``rig_a``, ``rig_b`` the geometries (per problem or shared).
    """

    R_ab: np.ndarray
    t_ab: np.ndarray
    rays_a: np.ndarray
    rays_b: np.ndarray
    rig_a: RigGeometry
    rig_b: RigGeometry

    @property
    def n(self) -> int:
        """The number of problems N."""
        return int(self.t_ab.shape[0])


def cap_directions(rng: np.random.Generator, n: int, axis: ArrayLike, half_angle: float) -> np.ndarray:
    """Unit vectors uniform on a spherical cap.

    Args:
        rng: the random generator.
        n: how many.
        axis: (3,) or (n, 3) the cap's centre direction (need not be unit).
        half_angle: the cap's half angle (radians).

    Returns:
        (n, 3) unit vectors.
    """
    axis = normalize(np.broadcast_to(np.asarray(axis, dtype=np.float64), (n, 3)))
    cos_t = rng.uniform(np.cos(half_angle), 1.0, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    sin_t = np.sqrt(1.0 - cos_t**2)
    # a basis perpendicular to each axis
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = normalize(np.cross(axis, helper))
    e2 = np.cross(axis, e1)
    return cos_t[:, None] * axis + sin_t[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)


def random_rigs(
    rng: np.random.Generator,
    n: int,
    baseline: float = 0.8,
    *,
    max_offset: float = 0.0,
    foot_range: tuple[float, float] = (0.5, 0.5),
    axis_tilt: float = 0.0,
) -> RigGeometry:
    """One random rig per problem.

    Args:
        baseline: ``d`` (metres).
        max_offset: camera offset from the L-R line, uniform in ``[0, max_offset] * d``,
            random direction perpendicular to the rod.
        foot_range: ``d_L / d`` uniform in this range (``(0.5, 0.5)``: camera midway;
            values outside [0, 1] put the camera beyond an LED).
        axis_tilt: the rod axis is the camera's x axis tilted by up to this angle (radians).
    """
    u = cap_directions(rng, n, [1.0, 0.0, 0.0], axis_tilt) if axis_tilt > 0 else np.tile([1.0, 0.0, 0.0], (n, 1))
    S = normalize(np.cross(u, rng.normal(size=(n, 3))))
    S *= (rng.uniform(0.0, max_offset, n) * baseline)[:, None]
    dL = rng.uniform(foot_range[0], foot_range[1], n) * baseline
    dR = baseline - dL
    F = -S
    return RigGeometry.from_markers(F - dL[:, None] * u, F + dR[:, None] * u)


def random_poses(
    rng: np.random.Generator,
    n: int,
    distance: tuple[float, float] = (3.5, 6.5),
    *,
    cone_a: float = np.radians(30),
    cone_b: float = np.radians(30),
    roll: float = np.pi,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses of B in A with each camera looking at the other.

    B's camera is at a distance uniform in ``distance`` in a direction within
    ``cone_a`` of A's optical axis; B's optical axis points within ``cone_b``
    of A's camera; B's roll about its optical axis is uniform in ``[-roll, roll]``
    (0: upright, facing A).

    Args:
        rng: the random generator.
        n: how many poses.
        distance: range of ``|t_ab|`` (metres).
        cone_a, cone_b, roll: the angles above (radians).

    Returns:
        ``R_ab`` (n, 3, 3), ``t_ab`` (n, 3).
    """
    l = rng.uniform(distance[0], distance[1], n)
    t = cap_directions(rng, n, [0.0, 0.0, 1.0], cone_a) * l[:, None]
    z = cap_directions(rng, n, -t, cone_b)
    x0 = np.broadcast_to([-1.0, 0.0, 0.0], z.shape)  # B's right is A's left when facing it
    x0 = normalize(x0 - np.sum(x0 * z, axis=1, keepdims=True) * z)
    y0 = np.cross(z, x0)
    R = np.stack([x0, y0, z], axis=2)
    Rz = rotation_about_axis(np.tile([0.0, 0.0, 1.0], (n, 1)), rng.uniform(-roll, roll, n))
    return R @ Rz, t


def observe(R_ab: ArrayLike, t_ab: ArrayLike, rig_a: RigGeometry, rig_b: RigGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free rays of given poses.

    Args:
        R_ab, t_ab: (N, 3, 3), (N, 3) poses of B in A.
        rig_a, rig_b: the geometries (batch size 1 or N).

    Returns:
        ``rays_a`` (N, 2, 3) A's unit rays to [B's L, B's R], ``rays_b`` (N, 2, 3) B's to [A's L, A's R].
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    LB, RB = rig_b.L_m, rig_b.R_m
    LA, RA = rig_a.L_m, rig_a.R_m
    XL = np.einsum("nij,nj->ni", R_ab, np.broadcast_to(LB, t_ab.shape)) + t_ab
    XR = np.einsum("nij,nj->ni", R_ab, np.broadcast_to(RB, t_ab.shape)) + t_ab
    YL = np.einsum("nji,nj->ni", R_ab, LA - t_ab)
    YR = np.einsum("nji,nj->ni", R_ab, RA - t_ab)
    return normalize(np.stack([XL, XR], axis=1)), normalize(np.stack([YL, YR], axis=1))


def random_problems(
    rng: np.random.Generator,
    n: int,
    *,
    distance: tuple[float, float] = (3.5, 6.5),
    baselines: tuple[float, float] = (0.831, 0.757),
    max_offset: float = 0.0,
    foot_range: tuple[float, float] = (0.5, 0.5),
    axis_tilt: float = 0.0,
    cone_a: float = np.radians(30),
    cone_b: float = np.radians(30),
    roll: float = np.pi,
) -> MutualProblem:
    """Random rigs (one per problem), random poses and their noise-free rays."""
    ga = random_rigs(rng, n, baselines[0], max_offset=max_offset, foot_range=foot_range, axis_tilt=axis_tilt)
    gb = random_rigs(rng, n, baselines[1], max_offset=max_offset, foot_range=foot_range, axis_tilt=axis_tilt)
    R, t = random_poses(rng, n, distance, cone_a=cone_a, cone_b=cone_b, roll=roll)
    ra, rb = observe(R, t, ga, gb)
    return MutualProblem(R_ab=R, t_ab=t, rays_a=ra, rays_b=rb, rig_a=ga, rig_b=gb)


def project(P: MutualProblem, camera_a: Camera, camera_b: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free raw pixels of a problem.

    Args:
        P: the problems.
        camera_a, camera_b: the cameras of rigs A and B.

    Returns:
        ``uv_a`` (N, 2, 2) in A's image of [B's L, B's R], ``uv_b`` (N, 2, 2)
        in B's image of [A's L, A's R]; NaN where a point does not project.
    """
    LB, RB = np.broadcast_to(P.rig_b.L_m, P.t_ab.shape), np.broadcast_to(P.rig_b.R_m, P.t_ab.shape)
    LA, RA = np.broadcast_to(P.rig_a.L_m, P.t_ab.shape), np.broadcast_to(P.rig_a.R_m, P.t_ab.shape)
    Xa = np.einsum("nij,nkj->nki", P.R_ab, np.stack([LB, RB], axis=1)) + P.t_ab[:, None]
    Xb = np.einsum("nji,nkj->nki", P.R_ab, np.stack([LA, RA], axis=1) - P.t_ab[:, None])
    return camera_a.pixels_from_rays(Xa), camera_b.pixels_from_rays(Xb)


def in_image(uv: np.ndarray, camera: Camera, margin_px: float = 0.0) -> np.ndarray:
    """Which rows of pixels lie inside the image.

    Args:
        uv: (N, K, 2) pixels.
        camera: the camera (its size is needed).
        margin_px: how far inside the image border (pixels).

    Returns:
        (N,) True where every pixel of the row is at least ``margin_px`` inside the image.
    """
    w, h = camera.size
    return np.all(np.isfinite(uv), axis=(1, 2)) & np.all(
        (uv[..., 0] >= margin_px - 0.5)
        & (uv[..., 0] <= w - 0.5 - margin_px)
        & (uv[..., 1] >= margin_px - 0.5)
        & (uv[..., 1] <= h - 0.5 - margin_px),
        axis=1,
    )


def take(P: MutualProblem, idx: ArrayLike | slice) -> MutualProblem:
    """The problems ``idx`` (index array, mask or slice) of ``P``."""
    return MutualProblem(
        R_ab=P.R_ab[idx],
        t_ab=P.t_ab[idx],
        rays_a=P.rays_a[idx],
        rays_b=P.rays_b[idx],
        rig_a=P.rig_a.take(idx),
        rig_b=P.rig_b.take(idx),
    )


def visible_problems(
    rng: np.random.Generator, n: int, rig_a: Rig, rig_b: Rig, *, margin_px: float = 10.0, **pose_kw: Any
) -> tuple[MutualProblem, np.ndarray, np.ndarray]:
    """``n`` random poses of two :class:`markercl.rig.Rig` with all four LEDs inside both images.

    Draws poses with :func:`random_poses` (keyword arguments passed on) and
    keeps those whose LEDs project at least ``margin_px`` inside both images.

    Args:
        rng: the random generator.
        n: how many problems.
        rig_a, rig_b: the rigs (their cameras need the image size).
        margin_px: how far inside both images every LED must be.
        **pose_kw: passed on to :func:`random_poses`.

    Returns:
        The problem (shared rig geometry) and its noise-free pixels ``uv_a``,
        ``uv_b`` (n, 2, 2).

    Raises:
        RuntimeError: the cones and images leave too few visible configurations.
    """
    ga, gb = RigGeometry.from_rig(rig_a), RigGeometry.from_rig(rig_b)
    keep_R, keep_t = [], []
    got = 0
    for _ in range(1000):
        R, t = random_poses(rng, max(2 * (n - got), 64), **pose_kw)
        ra, rb = observe(R, t, ga, gb)
        P = MutualProblem(R_ab=R, t_ab=t, rays_a=ra, rays_b=rb, rig_a=ga, rig_b=gb)
        uv_a, uv_b = project(P, rig_a.camera, rig_b.camera)
        ok = in_image(uv_a, rig_a.camera, margin_px) & in_image(uv_b, rig_b.camera, margin_px)
        keep_R.append(R[ok])
        keep_t.append(t[ok])
        got += int(ok.sum())
        if got >= n:
            break
    else:
        raise RuntimeError("could not draw enough visible configurations; widen the cones or the images")
    R = np.concatenate(keep_R)[:n]
    t = np.concatenate(keep_t)[:n]
    ra, rb = observe(R, t, ga, gb)
    P = MutualProblem(R_ab=R, t_ab=t, rays_a=ra, rays_b=rb, rig_a=ga, rig_b=gb)
    uv_a, uv_b = project(P, rig_a.camera, rig_b.camera)
    return P, uv_a, uv_b


def c905_like_camera(distortion: bool = True, name: str = "C905-like") -> Camera:
    """A camera like the Logitech C905 of Dugas et al. (Section 4): 1600 x 1200 px, 75 deg diagonal.

    Pinhole focal length for a 75-degree diagonal (1303.2 px) and, with
    ``distortion``, a mild barrel distortion (k1 = -0.05, k2 = 0.02) typical
    of such webcams; principal point at the image centre.

    Args:
        distortion: with the barrel distortion (else all coefficients 0).
        name: the camera's label.
    """
    from markercl.camera import Camera

    f = 1000.0 / np.tan(np.radians(37.5))
    dist = [-0.05, 0.02, 0.0, 0.0, 0.0] if distortion else [0.0] * 5
    return Camera(K=[[f, 0.0, 799.5], [0.0, f, 599.5], [0.0, 0.0, 1.0]], dist=dist, width=1600, height=1200, name=name)
