"""Keeping commands inside what the hexapod can do.

- :func:`project_towards_home`: an unreachable platform pose is scaled back
  towards home along the line from home (translation and rotation vector
  scaled together) to the farthest reachable pose on that line. Poses on a
  ray from home map continuously onto the workspace boundary: no jumps.
- :class:`LegMotionLimiter`: leg length commands limited to the actuator's
  speed and acceleration, transparent while the commands stay within them.
- :class:`SetpointConditioner`: both of the above and the inverse kinematics
  for a stream of platform setpoints (what the ``ik`` node does), and the
  platform motion the limited legs describe (what the ``inverse_dynamics``
  node computes the feed-forward for).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from hexapod.design import Design
from hexapod.kinematics import inverse_kinematics, is_reachable, platform_motion_from_legs_single

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Projection:
    """Result of :func:`project_towards_home` for one pose."""

    t_base: FloatArray  #: (3,) m, the reachable pose
    R_base_platform: FloatArray  #: (3, 3)
    scale: float  #: fraction of the excursion from home kept (1: the pose was reachable)

    @property
    def projected(self) -> bool:
        """True when the pose had to be moved."""
        return self.scale < 1.0


def project_towards_home(
    design: Design,
    t_base: ArrayLike,
    R_base_platform: ArrayLike,
    *,
    rounds: int = 5,
    candidates: int = 16,
) -> Projection:
    """The farthest reachable pose on the line from home to the given pose.

    The excursion from home (translation offset ``t - (0, 0, h0)`` and the
    rotation vector of ``R``) is scaled by ``lambda`` in [0, 1]; the largest
    ``lambda`` whose whole segment from home is reachable is found by
    ``rounds`` of ``candidates`` vectorised reachability checks, to a
    resolution of ``candidates**-rounds`` (1e-6 with the defaults), always
    on the reachable side.

    Parameters
    ----------
    design : Design
    t_base : array_like, shape (3,), m
    R_base_platform : array_like, shape (3, 3)
    """
    t = np.asarray(t_base, dtype=float).reshape(3)
    R = np.asarray(R_base_platform, dtype=float).reshape(3, 3)
    if bool(is_reachable(design, t, R)[0]):
        return Projection(t.copy(), R.copy(), 1.0)
    home = np.array([0.0, 0.0, design.geometry.home_height])
    offset = t - home
    rotvec = Rotation.from_matrix(R).as_rotvec()
    low, high = 0.0, 1.0  # segment [0, low] known reachable; high is not (or not checked)
    for _ in range(rounds):
        lam = low + (high - low) * np.arange(1, candidates + 1) / candidates
        ok = is_reachable(design, home + lam[:, None] * offset,
                          Rotation.from_rotvec(lam[:, None] * rotvec).as_matrix())
        bad = np.flatnonzero(~ok)
        first_bad = int(bad[0]) if bad.size else candidates
        if first_bad == candidates:  # all reachable up to high (only if high < 1)
            low = high
            break
        high = float(lam[first_bad])
        low = float(lam[first_bad - 1]) if first_bad > 0 else low
    R_out = Rotation.from_rotvec(low * rotvec).as_matrix()
    return Projection(home + low * offset, R_out, low)


class LegMotionLimiter:
    """Limits leg length commands to a speed and an acceleration.

    Each :meth:`step` moves the output towards the target length. While the
    target moves within the limits and the output is on it, the output equals
    the target exactly (the limiter is transparent). Otherwise the output
    approaches the target with at most ``max_speed`` and ``max_acceleration``,
    braking in time so it does not overshoot a target at rest.

    With ``synchronized`` (the default) the legs are limited together: when
    one leg must be slowed, every leg covers the same fraction of its way to
    the target in that step, so a target at rest is approached along the
    straight line in leg space and the platform moves close to the commanded
    direction (a pitch step stays a pitch, without sideways excursions from
    legs arriving at different times).

    Parameters
    ----------
    max_speed : float, m/s
    max_acceleration : float, m/s^2 (``inf``: speed limit only)
    synchronized : bool
    """

    def __init__(self, max_speed: float, max_acceleration: float, legs: int = 6,
                 synchronized: bool = True) -> None:
        if not max_speed > 0:
            raise ValueError(f"max_speed must be > 0 m/s, got {max_speed!r}")
        if not max_acceleration > 0:
            raise ValueError(f"max_acceleration must be > 0 m/s^2, got {max_acceleration!r}")
        self.max_speed = float(max_speed)
        self.max_acceleration = float(max_acceleration)
        self.legs = legs
        self.synchronized = synchronized
        self.length: FloatArray | None = None
        self.velocity = np.zeros(legs)

    def reset(self, length: ArrayLike, velocity: ArrayLike | None = None) -> None:
        """Start from a known leg state."""
        self.length = np.asarray(length, dtype=float).copy()
        self.velocity = np.zeros(self.legs) if velocity is None else np.asarray(velocity, dtype=float).copy()

    def step(self, dt: float, target_length: ArrayLike,
             target_velocity: ArrayLike | None = None) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
        """Advance by ``dt`` s towards the target.

        Returns
        -------
        length, velocity, acceleration : ndarray, shape (6,), m, m/s, m/s^2
        limited : bool
            True when the output differs from the target.
        """
        target = np.asarray(target_length, dtype=float)
        v_target = np.zeros(self.legs) if target_velocity is None else np.asarray(target_velocity, dtype=float)
        if self.length is None:
            self.reset(target, np.clip(v_target, -self.max_speed, self.max_speed))
            return target.copy(), self.velocity.copy(), np.zeros(self.legs), False
        assert self.length is not None
        gap = target - self.length
        v_required = gap / dt
        # How far off the target's path we would be moving with the target's
        # velocity, and the fastest approach that can still brake in time.
        off_path = gap - v_target * dt
        # Discrete braking: from k a dt, slowing by a dt per step, the output
        # covers a dt^2 k (k + 1) / 2 before it stops; solve for k.
        a_dt = self.max_acceleration * dt
        k = 0.5 * (np.sqrt(1.0 + 8.0 * np.abs(off_path) / (a_dt * dt)) - 1.0)
        v_brake = v_target + np.sign(off_path) * k * a_dt
        v_wanted = np.where(np.abs(v_required - v_target) <= np.abs(v_brake - v_target), v_required, v_brake)
        dv = self.max_acceleration * dt
        v_out = np.clip(v_wanted, self.velocity - dv, self.velocity + dv)
        v_out = np.clip(v_out, -self.max_speed, self.max_speed)
        if self.synchronized:
            moving = np.abs(gap) > 1e-12
            if np.any(moving):
                fraction = np.ones(self.legs)
                fraction[moving] = np.clip(v_out[moving] * dt / gap[moving], 0.0, 1.0)
                common = float(fraction.min())
                if common < 1.0:
                    v_out = common * gap / dt
        acceleration = (v_out - self.velocity) / dt
        length = self.length + v_out * dt
        limited = bool(np.any(np.abs(length - target) > 1e-12))
        if not limited:
            length = target.copy()
        self.length, self.velocity = length, v_out
        return length.copy(), v_out.copy(), acceleration, limited


@dataclass(frozen=True, eq=False)
class ConditionedSetpoint:
    """One platform setpoint after :meth:`SetpointConditioner.condition`, all in ``base``."""

    t_base: FloatArray  #: (3,) m, the pose after projection into the workspace
    R_base_platform: FloatArray  #: (3, 3)
    v_base: FloatArray  #: (3,) m/s, twist and acceleration scaled with the projection
    omega_base: FloatArray  #: (3,) rad/s
    a_base: FloatArray  #: (3,) m/s^2
    alpha_base: FloatArray  #: (3,) rad/s^2
    lengths: FloatArray  #: (6,) m, the leg setpoints after the motion limiter
    length_rates: FloatArray  #: (6,) m/s
    length_accelerations: FloatArray  #: (6,) m/s^2
    scale: float  #: projection scale (1: the pose was reachable)
    limited: bool  #: the leg motion limiter changed the leg setpoints

    @property
    def projected(self) -> bool:
        """True when the pose was moved into the workspace."""
        return self.scale < 1.0

    @property
    def setpoint_motion(self) -> tuple[FloatArray, ...]:
        """``(t, R, v, omega, a, alpha)`` of the (projected) setpoint itself."""
        return (self.t_base, self.R_base_platform, self.v_base, self.omega_base, self.a_base, self.alpha_base)


class SetpointConditioner:
    """Platform setpoints to safe leg setpoints: projection, inverse kinematics, motion limiter.

    For each setpoint in turn, :meth:`condition` projects an unreachable
    pose towards home (:func:`project_towards_home`, twist and acceleration
    scaled alike), computes the leg lengths, rates and accelerations and
    passes them through a synchronised :class:`LegMotionLimiter` with the
    design's ``actuator.max_speed`` and ``actuator.max_acceleration``.

    :meth:`motion` gives the platform motion that the limited leg setpoints
    describe. The ``ik`` node and the ``inverse_dynamics`` node each run a
    conditioner on the same ``platform/setpoint`` stream, so the
    feed-forward is computed for the motion the legs are commanded to make.
    For a step that is the speed-limited move, not the static forces of the
    end pose from the first instant on.

    Parameters
    ----------
    design : Design
    limit_leg_motion : bool
        False: no motion limiter (projection and inverse kinematics only).
    """

    def __init__(self, design: Design, limit_leg_motion: bool = True) -> None:
        self.design = design
        act = design.actuator
        self.limiter = LegMotionLimiter(act.max_speed, act.max_acceleration) if limit_leg_motion else None
        self.last_time: float | None = None
        self._last_pose: tuple[FloatArray, FloatArray] | None = None

    def reset(self) -> None:
        """Forget the previous setpoints: the next one is taken as it comes."""
        self.last_time = None
        self._last_pose = None

    def condition(self, t_base: ArrayLike, R_base_platform: ArrayLike, v_base: ArrayLike,
                  omega_base: ArrayLike, a_base: ArrayLike, alpha_base: ArrayLike,
                  time: float) -> ConditionedSetpoint:
        """Condition the setpoint stamped ``time`` (s).

        The inputs must be finite, shapes (3,) and (3, 3). The limiter runs
        with the time since the previous setpoint; on the first setpoint, or
        when time does not advance, it restarts at this setpoint.
        """
        t = np.asarray(t_base, dtype=float).reshape(3)
        R = np.asarray(R_base_platform, dtype=float).reshape(3, 3)
        twist = [np.asarray(x, dtype=float).reshape(3) for x in (v_base, omega_base, a_base, alpha_base)]
        projection = project_towards_home(self.design, t, R)
        if projection.projected:
            t, R = projection.t_base, projection.R_base_platform
            twist = [x * projection.scale for x in twist]
        v, w, a, alpha = twist
        kin = inverse_kinematics(self.design, t, R, v, w, a, alpha)
        length, rate, accel = kin.L[0], kin.Ldot[0], kin.Lddot[0]
        dt = 0.0 if self.last_time is None else float(time) - self.last_time
        self.last_time = float(time)
        limited = False
        if self.limiter is not None:
            if dt <= 0.0:
                self.limiter.reset(length, np.clip(rate, -self.limiter.max_speed, self.limiter.max_speed))
            else:
                lim_length, lim_rate, lim_accel, limited = self.limiter.step(dt, length, rate)
                if limited:
                    length, rate, accel = lim_length, lim_rate, lim_accel
        return ConditionedSetpoint(t, R, v, w, a, alpha, length, rate, accel, projection.scale, limited)

    def motion(self, setpoint: ConditionedSetpoint) -> tuple[FloatArray, ...] | None:
        """``(t, R, v, omega, a, alpha)`` of the platform moving the legs as ``setpoint`` commands them.

        Unlimited setpoints give their own (projected) motion. Limited ones
        give :func:`hexapod.kinematics.platform_motion_from_legs_single` of
        the leg setpoints, warm-started from the previous pose; None if its
        forward kinematics does not converge.
        """
        if not setpoint.limited:
            self._last_pose = (setpoint.t_base, setpoint.R_base_platform)
            return setpoint.setpoint_motion
        guess = self._last_pose or (setpoint.t_base, setpoint.R_base_platform)
        motion = platform_motion_from_legs_single(self.design, setpoint.lengths, setpoint.length_rates,
                                                  setpoint.length_accelerations, guess)
        self._last_pose = None if motion is None else (motion[0], motion[1])
        return motion
