r"""Seeded synthetic streams: a robot and a camera recording a continuous motion at two rates,
on two clocks, with jitter and dropped samples.

Motion. The viewer (the camera for eye-in-hand, the target for eye-to-hand) moves smoothly on
the spherical cap of :func:`handeye.sim.simulate` above what it looks at: its polar angle,
azimuth, distance, roll and tilt are sums of slow sinusoids of a warped time
``s(t) = t + a sin(2 pi f_w t) / (2 pi f_w)``, so the motion speeds up and slows down
(``ds/dt = 1 + a cos(2 pi f_w t)``, ``a = 0.8``): slow phases for keyframes, and a speed
profile that tells the time offset.

Clocks. True time ``u``. The robot samples at ``u_k = k / robot_rate`` and stamps them with its
clock, ``u_k + e_k``; the camera samples at ``v_j = phase + j / camera_rate`` and stamps them
``v_j - time_offset + e'_j``, so that the robot stream at (camera stamp + ``time_offset``) is
the camera's instant: ``time_offset`` is the robot clock minus the camera clock, the quantity
``calibrate(..., time_offset="auto")`` estimates. ``e``, ``e'`` are the stamp jitters
(Gaussian, clipped to a third of a period so the stamps stay ordered). A share ``drop`` of the
samples of each stream is removed at random. Pose noise as :func:`handeye.sim.add_noise`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from handeye.errors import InputError
from handeye.geometry import matrix_from_rotvec, transform_from, transform_inverse
from handeye.geometry.se3 import RandomLike, _rng
from handeye.sim.trajectories import Noise, _look_at, add_noise, draw_rig

__all__ = ["SimulatedStreams", "simulate_streams"]

Array = NDArray[np.float64]

#: Depth of the speed modulation ``a`` (module docstring).
WARP_DEPTH = 0.8


@dataclass(frozen=True)
class SimulatedStreams:
    """Two stamped streams and the truth behind them.

    ``robot_stamps`` (n,) and ``T_base_gripper`` (n, 4, 4) on the robot clock,
    ``camera_stamps`` (m,) and ``T_cam_target`` (m, 4, 4) on the camera clock;
    ``time_offset`` (robot clock minus camera clock, seconds); ``camera_times`` (m,) the true
    instants of the camera samples (robot clock), ``true_T_base_gripper_at_camera`` (m, 4, 4)
    the noise-free gripper there.
    """

    setup: str
    X: Array
    Y: Array
    robot_stamps: Array
    T_base_gripper: Array
    camera_stamps: Array
    T_cam_target: Array
    time_offset: float
    camera_times: Array
    true_T_base_gripper_at_camera: Array
    noise: Noise


@dataclass(frozen=True)
class _Motion:
    """The random constants of one smooth motion."""

    phases: Array
    rates: Array
    spread: float
    warp_rate: float

    def viewer(self, t: Array) -> Array:
        """``T_fixed_viewer`` (n, 4, 4) at true times ``t``."""
        w = 2 * np.pi * self.warp_rate
        s = t + WARP_DEPTH * np.sin(w * t) / w
        ph, f = self.phases, 2 * np.pi * self.rates
        polar = self.spread * (0.55 + 0.45 * np.sin(f[0] * s + ph[0]))
        azimuth = ph[1] + 1.5 * np.sin(f[1] * s + ph[2])
        radius = 0.45 + 0.1 * np.sin(f[2] * s + ph[3])
        eye = radius[:, None] * np.stack(
            [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], -1
        )
        R = _look_at(eye, np.zeros(3), np.array([0.0, 1.0, 0.0]))
        roll = 1.2 * np.sin(f[3] * s + ph[4])
        tilt = np.radians(6.0) * np.stack(
            [np.sin(f[4] * s + ph[5]), np.cos(f[5] * s + ph[6]), np.zeros_like(s)], -1
        )
        return transform_from(
            R @ matrix_from_rotvec(tilt) @ matrix_from_rotvec(np.outer(roll, [0.0, 0.0, 1.0])),
            eye,
        )


def _stamps(
    times: Array, jitter: float, period: float, drop: float, gen: np.random.Generator
) -> tuple[Array, Array]:
    """The kept sample instants and their stamps (jitter clipped to a third of a period)."""
    keep = gen.uniform(size=len(times)) >= drop
    keep[[0, -1]] = True
    e = np.clip(jitter * gen.standard_normal(len(times)), -period / 3, period / 3)
    return times[keep], (times + e)[keep]


def _check(duration: float, robot_rate: float, camera_rate: float, drop: float) -> None:
    for name, value in (
        ("duration", duration),
        ("robot_rate", robot_rate),
        ("camera_rate", camera_rate),
    ):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"simulate_streams: {name} must be a positive number, got {value}")
    if not 0.0 <= drop < 0.5:
        raise InputError(f"simulate_streams: drop must be a fraction in [0, 0.5), got {drop}")
    if duration * camera_rate < 10:
        raise InputError("simulate_streams: fewer than 10 camera samples; lengthen the duration")


def simulate_streams(
    duration: float = 20.0,
    *,
    robot_rate: float = 200.0,
    camera_rate: float = 30.0,
    time_offset: float = 0.05,
    robot_jitter: float = 1e-4,
    camera_jitter: float = 5e-4,
    drop: float = 0.05,
    setup: str = "eye-in-hand",
    noise: Noise | None = None,
    rng: RandomLike = None,
    spread_deg: float = 40.0,
) -> SimulatedStreams:
    """Two streams of ``duration`` seconds (module docstring).

    Parameters
    ----------
    duration : float
        Seconds of the camera stream; the robot stream covers it with ``|time_offset|`` and
        half a second to spare on each side.
    robot_rate, camera_rate : float
        Samples per second.
    time_offset : float
        Robot clock minus camera clock, seconds.
    robot_jitter, camera_jitter : float
        1-sigma of the stamp errors, seconds.
    drop : float
        Share of the samples of each stream removed at random.
    setup, noise, rng, spread_deg
        As :func:`handeye.sim.simulate` (noise default :meth:`Noise.typical`).

    Examples
    --------
    >>> s = simulate_streams(5.0, robot_rate=100.0, camera_rate=20.0, drop=0.0, rng=0)
    >>> s.T_base_gripper.shape[0] > 4 * s.T_cam_target.shape[0]
    True
    """
    if setup not in ("eye-in-hand", "eye-to-hand"):
        raise InputError(f"unknown setup {setup!r}; expected one of: eye-in-hand, eye-to-hand")
    _check(duration, robot_rate, camera_rate, drop)
    gen = _rng(rng)
    noise = Noise.typical() if noise is None else noise
    X, fixed = draw_rig(gen)
    motion = _Motion(
        phases=gen.uniform(0, 2 * np.pi, 7),
        rates=gen.uniform(0.04, 0.12, 6),
        spread=np.radians(spread_deg),
        warp_rate=gen.uniform(0.08, 0.15),
    )
    Y = (
        fixed
        if setup == "eye-in-hand"
        else fixed @ transform_from(matrix_from_rotvec([np.pi, 0.0, 0.0]), [0.0, 0.0, 0.9])
    )

    def gripper(t: Array) -> Array:
        viewer = motion.viewer(t)
        if setup == "eye-in-hand":
            return Y @ viewer @ transform_inverse(X)
        return Y @ transform_inverse(viewer) @ transform_inverse(X)

    margin = abs(time_offset) + 0.5
    k = np.arange(-margin * robot_rate, (duration + margin) * robot_rate + 1)
    r_times, r_stamps = _stamps(k / robot_rate, robot_jitter, 1 / robot_rate, drop, gen)
    j = np.arange(0, duration * camera_rate)
    c_times, c_stamps = _stamps(
        gen.uniform(0, 1 / camera_rate) + j / camera_rate, camera_jitter, 1 / camera_rate, drop, gen
    )
    G_true_c = gripper(c_times)
    if setup == "eye-in-hand":
        C = transform_inverse(X) @ transform_inverse(G_true_c) @ Y
    else:
        C = transform_inverse(Y) @ G_true_c @ X
    G = add_noise(
        gripper(r_times),
        np.radians(noise.robot_rotation_deg),
        noise.robot_translation_mm / 1e3,
        gen,
    )
    C = add_noise(C, np.radians(noise.camera_rotation_deg), noise.camera_translation_mm / 1e3, gen)
    return SimulatedStreams(
        setup=setup,
        X=X,
        Y=Y,
        robot_stamps=r_stamps,
        T_base_gripper=G,
        camera_stamps=c_stamps - time_offset,
        T_cam_target=C,
        time_offset=float(time_offset),
        camera_times=c_times,
        true_T_base_gripper_at_camera=G_true_c,
        noise=noise,
    )
