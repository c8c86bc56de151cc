"""Optimal point-to-point trunk trajectories (parameter optimization).

(Being built: see issue 3.) The :class:`Trajectory` container is the contract
between planning, static optimization and simulation.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Trajectory:
  """A planned movement sampled on a uniform time grid.

  Attributes:
    times_s: ``(n_frames,)`` s, from 0 to the duration.
    angles_rad: ``(n_frames, 3)`` Cardan angles (flexion, lateral bending, twist).
    rates_rad_s: ``(n_frames, 3)`` their time derivatives.
    accelerations_rad_s2: ``(n_frames, 3)`` their second derivatives.
    qpos: ``(n_frames, 4)`` ball-joint quaternions.
    qvel: ``(n_frames, 3)`` trunk-frame angular velocity, rad/s.
    qacc: ``(n_frames, 3)`` trunk-frame angular acceleration, rad/s^2.
    torques_nm: ``(n_frames, 3)`` net muscular torque (ball-joint generalized
      force, trunk axes), N m, from :func:`mjtrunk.inverse.net_joint_torques`.
    cost: name of the cost that was minimised.
    coefficients: ``(3, n_basis)`` basis-function coefficients per DoF.
    cost_value: the optimal cost.
    diagnostics: solver information (iterations, status, solve time...).
  """

  times_s: np.ndarray
  angles_rad: np.ndarray
  rates_rad_s: np.ndarray
  accelerations_rad_s2: np.ndarray
  qpos: np.ndarray
  qvel: np.ndarray
  qacc: np.ndarray
  torques_nm: np.ndarray
  cost: str = "min_jerk"
  coefficients: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 0)))
  cost_value: float = float("nan")
  diagnostics: dict = dataclasses.field(default_factory=dict)

  @property
  def n_frames(self) -> int:
    return self.times_s.shape[0]

  @property
  def duration_s(self) -> float:
    return float(self.times_s[-1] - self.times_s[0])
