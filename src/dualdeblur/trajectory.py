"""Camera-shake trajectories and the MDFs they give over exposure windows.

One rigid dual-lens rig shakes along one rotation trajectory ``R(t)``; each
lens integrates it over its own exposure window, which gives it its own motion
density function (MDF, DESIGN.md §2): the fraction of that window spent at
each pose. Equal windows give equal MDFs, different windows different ones.

The synthetic shake model (:func:`shake_trajectory`) imitates the hand-held
recordings of Köhler et al. (ECCV 2012), the trajectories the paper's
synthetic experiments used: smooth, curved, low-frequency pan/tilt drift, a
smaller roll, and a weak physiological tremor. See ``docs/trajectory.md`` for
the model, its parameters and the magnitudes it produces.

Conventions
-----------
* OpenCV frame (x right, y down, z forward); poses are rotation vectors
  (axis * angle, radians) of the rig, the same for both lenses (the rig is
  rigid), about the centre of rotation of the rig (``Rig.cor``).
* Rotation about x is tilt (moves the image vertically), about y is pan
  (horizontally), about z is roll (rotates the image about its centre).
* The identity pose is where the sharp (latent) images are. A trajectory of
  :func:`shake_trajectory` starts there; :meth:`Trajectory.centred` moves it
  so that the mean pose over a window is the identity, the output pose of the
  simulator and of DL-BMD (the exposure-weighted mean pose of the narrow
  lens, docs/model.md "The output pose"). A window whose mean pose is not the
  identity has an MDF offset from it.
* Times are seconds on the rig's common clock (``Lens.exposure``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from .poses import PoseGrid, splat_to_grid

__all__ = [
    "DRIFT_SPEED_DPS",
    "DRIFT_TAU_S",
    "ROLL_RATIO",
    "TREMOR_BAND_HZ",
    "TREMOR_SPEED_DPS",
    "Trajectory",
    "mdf_from_trajectory",
    "scale_to_blur",
    "shake_trajectory",
]

#: RMS angular velocity of the pan/tilt drift, per axis (deg/s). Modelling
#: choice: hand-held shake is usually quoted at a few deg/s, which gives
#: blur of a few to a few tens of pixels at phone focal lengths and 1/30 s to
#: 1/5 s exposures (docs/trajectory.md).
DRIFT_SPEED_DPS = 2.0
#: Correlation time of the drift's angular velocity (s), the time constant of
#: the Ornstein-Uhlenbeck process: the velocity turns over ~0.1 s, so a
#: 1/30 s - 1/5 s exposure sees a smoothly curved path.
DRIFT_TAU_S = 0.08
#: Roll (about z) relative to pan/tilt, for drift and tremor alike.
ROLL_RATIO = 0.3
#: Peak angular velocity of the physiological tremor per pan/tilt axis (deg/s);
#: at 10 Hz this is an angle amplitude of 0.008 deg.
TREMOR_SPEED_DPS = 0.5
#: Frequency band of the physiological tremor (Hz), drawn uniformly.
TREMOR_BAND_HZ = (8.0, 12.0)


def _as_window(window) -> tuple[float, float]:
    w = np.asarray(window, dtype=np.float64)
    if w.shape != (2,):
        raise ValueError(f"window must be (start, end) in seconds, got {window!r}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"window must be finite, got {window!r}")
    if not w[1] > w[0]:
        raise ValueError(f"window end must be after start, got start={w[0]:g} end={w[1]:g} s")
    return float(w[0]), float(w[1])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A rotation trajectory of the rig, sampled uniformly in time.

    Parameters
    ----------
    times : (T,) float64 ndarray, seconds
        Sample times, ``T >= 2``, strictly increasing, uniformly spaced.
    rotvecs : (T, 3) float64 ndarray, radians
        Pose of the rig (rotation vector) at each time.

    Notes
    -----
    Between samples the pose is the linear interpolation of the rotation
    vectors (between samples ~1 ms apart the difference from interpolating
    rotations is negligible for shake). The arrays are copied and made
    read-only.
    """

    times: np.ndarray
    rotvecs: np.ndarray

    def __post_init__(self):
        t = np.array(self.times, dtype=np.float64)
        r = np.array(self.rotvecs, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] < 2:
            raise ValueError(f"times must be a (T,) array with T >= 2, got shape {t.shape}")
        if r.shape != (t.shape[0], 3):
            raise ValueError(f"rotvecs must have shape ({t.shape[0]}, 3), got {r.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite, got NaN or inf")
        if not np.all(np.isfinite(r)):
            raise ValueError("rotvecs must be finite, got NaN or inf")
        dt = np.diff(t)
        if not np.all(dt > 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise ValueError(
                f"times must be strictly increasing, got times[{k}]={t[k]:g} "
                f">= times[{k + 1}]={t[k + 1]:g}"
            )
        mean_dt = (t[-1] - t[0]) / (t.shape[0] - 1)
        if np.max(np.abs(dt - mean_dt)) > 1e-6 * mean_dt:
            raise ValueError(
                f"times must be uniformly spaced, got spacings from {dt.min():g} "
                f"to {dt.max():g} s (expected {mean_dt:g} s)"
            )
        t.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "rotvecs", r)

    # ----------------------------------------------------------------- basics
    def __len__(self) -> int:
        return self.times.shape[0]

    @property
    def dt(self) -> float:
        """Sample spacing (s)."""
        return float((self.times[-1] - self.times[0]) / (len(self) - 1))

    @property
    def span(self) -> tuple[float, float]:
        """``(times[0], times[-1])`` in seconds: the windows it can serve."""
        return float(self.times[0]), float(self.times[-1])

    def angular_velocity(self) -> np.ndarray:
        """(T, 3) float64 ndarray, rad/s: time derivative of ``rotvecs``.

        Central differences inside, one-sided at the ends (``np.gradient``).
        """
        return np.gradient(self.rotvecs, self.times, axis=0)

    def pose_at(self, t) -> np.ndarray:
        """Linearly interpolated poses at times ``t``.

        Parameters
        ----------
        t : (M,) array_like, seconds, inside :attr:`span`

        Returns
        -------
        (M, 3) float64 ndarray, radians.
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return np.stack([np.interp(t, self.times, self.rotvecs[:, k]) for k in range(3)], axis=1)

    # --------------------------------------------------------------- windows
    def poses_in(self, window) -> tuple[np.ndarray, np.ndarray]:
        """Poses visited during an exposure window, with their time fractions.

        Parameters
        ----------
        window : (2,) array_like, seconds
            ``(start, end)``, inside :attr:`span`, ``end > start``. Need not
            fall on sample times.

        Returns
        -------
        poses : (M, 3) float64 ndarray, radians
            Poses at the midpoints of ``M = ceil((end - start) / dt)`` equal
            sub-intervals of the window (``dt`` the trajectory's spacing).
        weights : (M,) float64 ndarray
            ``1 / M`` each: the fraction of the window's time each pose
            stands for; they sum to 1.

        Notes
        -----
        The midpoint rule integrates the exposure ``(1/t_e) ∫ δ(p - R(t)) dt``
        of Eq. 2 with the trajectory's own time resolution; the result depends
        only on the trajectory and the window, so equal windows give identical
        samples.
        """
        start, end = _as_window(window)
        t0, t1 = self.span
        tol = 1e-9 * max(1.0, abs(t0), abs(t1))
        if start < t0 - tol or end > t1 + tol:
            raise ValueError(
                f"window ({start:g}, {end:g}) s must lie inside the trajectory's "
                f"span [{t0:g}, {t1:g}] s; use a longer trajectory"
            )
        m = max(1, int(math.ceil((end - start) / self.dt - 1e-9)))
        ts = start + (np.arange(m) + 0.5) * ((end - start) / m)
        return self.pose_at(ts), np.full(m, 1.0 / m)

    def mean_pose(self, window) -> np.ndarray:
        """The exposure-weighted mean pose over a window.

        Parameters
        ----------
        window : (2,) array_like, seconds, inside :attr:`span`

        Returns
        -------
        (3,) float64 ndarray, radians
            The mean of :meth:`poses_in`'s poses with their weights: the
            centroid of the window's MDF.
        """
        poses, weights = self.poses_in(window)
        return weights @ poses

    def centred(self, window) -> Trajectory:
        """The same motion with its mean pose over ``window`` at the identity.

        Parameters
        ----------
        window : (2,) array_like, seconds, inside :attr:`span`

        Returns
        -------
        Trajectory
            Same times; rotation vectors minus :meth:`mean_pose` of the
            window (the first-order change of reference of small rotations,
            the one the MDF's lattice of rotation vectors uses).
        """
        return Trajectory(self.times, self.rotvecs - self.mean_pose(window))

    def extent_px(self, window, focal_px: float, half_diagonal_px: float) -> float:
        """Largest image motion (pixels) from the identity pose over a window.

        Parameters
        ----------
        window : (2,) array_like, seconds
        focal_px : float, pixels
            Focal length of the lens.
        half_diagonal_px : float, pixels
            Half the image diagonal, ``0.5 * hypot(W, H)``.

        Returns
        -------
        float, pixels
            ``max_k hypot(f rx_k, f ry_k) + r |rz_k|`` over the samples of
            :meth:`poses_in`: how far, in the small-angle approximation, a
            pose inside the window moves an image point away from where the
            identity pose puts it (pan/tilt at the centre plus roll at the
            corner, a bound on the motion anywhere in the image).

        Notes
        -----
        This measures motion from the identity pose, not the window's own
        spread: it is the range a pose grid centred on the identity
        (:func:`dualdeblur.poses.pose_grid`) must cover. The translation term
        ``(1/Z) K (I - R) l_c`` of Eq. 4 is ignored (it is small for scenes
        much farther than the COR).
        """
        f, r = float(focal_px), float(half_diagonal_px)
        if not (np.isfinite(f) and f > 0):
            raise ValueError(f"focal_px must be > 0, got {focal_px!r}")
        if not (np.isfinite(r) and r >= 0):
            raise ValueError(f"half_diagonal_px must be >= 0, got {half_diagonal_px!r}")
        p, _ = self.poses_in(window)
        return float(np.max(np.hypot(f * p[:, 0], f * p[:, 1]) + r * np.abs(p[:, 2])))

    def scaled(self, factor: float) -> Trajectory:
        """The same path with every rotation vector multiplied by ``factor``."""
        k = float(factor)
        if not np.isfinite(k):
            raise ValueError(f"scale factor must be finite, got {factor!r}")
        return Trajectory(self.times, self.rotvecs * k)

    # ------------------------------------------------------------------- I/O
    def to_npz_dict(self) -> dict:
        """``{"times": (T,), "rotvecs": (T, 3)}`` for ``np.savez``."""
        return {"times": np.array(self.times), "rotvecs": np.array(self.rotvecs)}

    @classmethod
    def from_npz_dict(cls, d: Mapping) -> Trajectory:
        """Inverse of :meth:`to_npz_dict` (accepts an ``np.load`` result)."""
        missing = [k for k in ("times", "rotvecs") if k not in d]
        if missing:
            raise ValueError(
                f"trajectory data needs keys 'times' and 'rotvecs', missing {missing[0]!r}"
            )
        return cls(np.asarray(d["times"]), np.asarray(d["rotvecs"]))


def _positive(name: str, value) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def _non_negative(name: str, value) -> float:
    v = float(value)
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def shake_trajectory(
    duration: float,
    *,
    rng=None,
    rate_hz: float = 1000.0,
    drift_speed_dps: float = DRIFT_SPEED_DPS,
    drift_tau_s: float = DRIFT_TAU_S,
    roll_ratio: float = ROLL_RATIO,
    tremor_speed_dps: float = TREMOR_SPEED_DPS,
    tremor_band_hz: tuple[float, float] = TREMOR_BAND_HZ,
) -> Trajectory:
    """A seeded, realistic hand-held rotation trajectory on ``[0, duration]``.

    Parameters
    ----------
    duration : float, seconds
        Length of the trajectory (> 0); it must cover every exposure window.
    rng : None, int or numpy.random.Generator
        Seed or generator (``np.random.default_rng(rng)``).
    rate_hz : float, Hz
        Sampling rate; the spacing is at most ``1 / rate_hz``.
    drift_speed_dps : float, deg/s
        RMS angular velocity of the drift per pan/tilt axis (x, y).
    drift_tau_s : float, seconds
        Correlation time of the drift's angular velocity.
    roll_ratio : float
        Roll (z) amplitude relative to pan/tilt, drift and tremor.
    tremor_speed_dps : float, deg/s
        Peak angular velocity of the tremor per pan/tilt axis (0 = none).
    tremor_band_hz : (2,) float, Hz
        The tremor frequency is drawn uniformly in this band.

    Returns
    -------
    Trajectory
        ``rotvecs[0] == 0`` (starts at the identity pose).

    Notes
    -----
    Angular velocity per axis ``a`` is ``omega_a(t) = s_a (u_a(t) + v_a(t))``
    with ``s = (1, 1, roll_ratio)``:

    * drift ``u_a``: an Ornstein-Uhlenbeck process, stationary standard
      deviation ``drift_speed_dps`` and time constant ``drift_tau_s``
      (``du = -u/tau dt + sigma sqrt(2/tau) dW``), sampled exactly
      (``u[k+1] = a u[k] + sigma sqrt(1 - a^2) xi``, ``a = exp(-dt/tau)``) and
      started from its stationary law, so the camera is already moving when
      the exposure opens. Its spectrum is flat below ``1/(2 pi tau)`` (2 Hz
      by default) and falls as ``1/f^2`` above: smooth, curved paths.
    * tremor ``v_a``: ``A cos(2 pi f t + phi_a)``, ``A = tremor_speed_dps``,
      one frequency ``f`` in ``tremor_band_hz``, an independent phase per axis.

    The pose is the integral of the angular velocity (trapezoidal for the
    drift, exact for the tremor); it equals the composed body rotation to
    first order in the angle (< 1 % relative below 0.5 deg). References:
    Köhler et al., "Recording and playback of camera shake", ECCV 2012 (shake
    is dominated by low-frequency rotation, roll small); physiological tremor
    at 8-12 Hz is textbook physiology. The numbers are modelling choices,
    documented in ``docs/trajectory.md``.
    """
    duration = _positive("duration", duration)
    rate_hz = _positive("rate_hz", rate_hz)
    sigma = math.radians(_non_negative("drift_speed_dps", drift_speed_dps))
    tau = _positive("drift_tau_s", drift_tau_s)
    roll_ratio = _non_negative("roll_ratio", roll_ratio)
    tremor = math.radians(_non_negative("tremor_speed_dps", tremor_speed_dps))
    band = np.asarray(tremor_band_hz, dtype=np.float64)
    if band.shape != (2,) or not np.all(np.isfinite(band)) or not 0 < band[0] <= band[1]:
        raise ValueError(f"tremor_band_hz must be (low, high) with 0 < low <= high, got {band}")
    gen = np.random.default_rng(rng)

    n = max(2, int(math.ceil(duration * rate_hz - 1e-9)) + 1)
    t = np.linspace(0.0, duration, n)
    dt = duration / (n - 1)
    a = math.exp(-dt / tau)
    noise = gen.standard_normal((n, 3))
    drive = sigma * math.sqrt(1.0 - a * a) * noise
    drive[0] = sigma * noise[0]
    u = lfilter([1.0], [1.0, -a], drive, axis=0)  # u[k] = a u[k-1] + drive[k]
    drift = np.zeros((n, 3))
    drift[1:] = np.cumsum(0.5 * (u[1:] + u[:-1]) * dt, axis=0)

    freq = gen.uniform(band[0], band[1])
    phase = gen.uniform(0.0, 2.0 * math.pi, size=3)
    w = 2.0 * math.pi * freq
    shake = (tremor / w) * (np.sin(w * t[:, None] + phase) - np.sin(phase))

    rotvecs = (drift + shake) * np.array([1.0, 1.0, roll_ratio])
    return Trajectory(t, rotvecs)


def scale_to_blur(traj: Trajectory, window, lens, blur_px: float) -> Trajectory:
    """Scale a trajectory so that its image motion over a window is ``blur_px``.

    Parameters
    ----------
    traj : Trajectory
    window : (2,) array_like, seconds, or None
        Exposure window; ``None`` means ``lens.exposure``.
    lens : dualdeblur.camera.Lens
        Lens on which the blur is measured (``focal_px``, ``width``,
        ``height``; half-diagonal ``0.5 * hypot(W, H)``).
    blur_px : float, pixels
        Target :meth:`Trajectory.extent_px` (>= 0).

    Returns
    -------
    Trajectory
        ``traj.scaled(blur_px / extent)``; ``extent_px`` is linear in the
        rotation vectors, so the result hits ``blur_px`` up to rounding.
    """
    blur = _non_negative("blur_px", blur_px)
    if window is None:
        window = lens.exposure
    half_diag = 0.5 * math.hypot(lens.width, lens.height)
    extent = traj.extent_px(window, lens.focal_px, half_diag)
    if not extent > 0:
        raise ValueError(
            "cannot scale a trajectory that does not move during the window "
            f"(extent {extent:g} px); use another trajectory or window"
        )
    return traj.scaled(blur / extent)


def mdf_from_trajectory(
    traj: Trajectory, window, grid: PoseGrid, *, mode: str = "linear"
) -> np.ndarray:
    """The MDF of an exposure window on a pose grid.

    Parameters
    ----------
    traj : Trajectory
    window : (2,) array_like, seconds
    grid : dualdeblur.poses.PoseGrid
    mode : {"linear", "nearest"}
        Splatting of :func:`dualdeblur.poses.splat_to_grid`; ``"linear"``
        (trilinear) preserves the weighted mean pose.

    Returns
    -------
    (N,) float64 ndarray
        Non-negative; sums to 1 when every pose of the window falls inside
        the grid. A ``UserWarning`` is issued when more than 1 % of the
        weight fell outside (enlarge the grid's ``max_blur_px``).
    """
    if not isinstance(grid, PoseGrid):
        raise TypeError(f"grid must be a dualdeblur.poses.PoseGrid, got {type(grid).__name__}")
    poses, weights = traj.poses_in(window)
    mdf = splat_to_grid(poses, weights, grid, mode=mode)
    lost = 1.0 - float(mdf.sum())
    if lost > 0.01:
        warnings.warn(
            f"{100 * lost:.1f} % of the exposure fell outside the pose grid; "
            "enlarge the grid (max_blur_px) or reduce the blur",
            stacklevel=2,
        )
    return mdf
