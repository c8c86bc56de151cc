"""Inverse dynamics: the net joint torque a movement needs.

The *net muscular torque* of the paper is what the 18 muscles together (their
active and passive forces) must deliver at L5/S1. MuJoCo's ``mj_inverse``
returns ``qfrc_inverse = M(q) qacc + c(q, qvel) - qfrc_passive``, the total
generalized force that actuators and applied loads must supply; muscle
passive force is part of ``actuator_force`` (MuJoCo's muscle *bias*), not of
``qfrc_passive``, so

    net_muscular_torque = qfrc_inverse - external generalized force

and static optimization later splits it into ``gain * act`` and ``bias``.
Torques are generalized forces of the ball joint: moments about the trunk
(child-frame) axes, N m.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjtrunk.errors import InputError


def net_joint_torques(model: mujoco.MjModel, qpos, qvel, qacc, external=None,
                      data: mujoco.MjData | None = None) -> np.ndarray:
  """Net muscular torque along a movement from ``mj_inverse``.

  Args:
    model: the trunk model.
    qpos: ``(n_frames, 4)`` ball-joint quaternions.
    qvel: ``(n_frames, 3)`` trunk-frame angular velocities, rad/s.
    qacc: ``(n_frames, 3)`` trunk-frame angular accelerations, rad/s^2.
    external: optional ``(n_frames, 3)`` external generalized forces (e.g.
      a load in the hands), N m in the trunk frame.
    data: scratch ``MjData`` (allocated if omitted).

  Returns:
    ``(n_frames, 3)`` torques the muscles must deliver, N m, trunk frame.
  """
  qpos, qvel, qacc = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (qpos, qvel, qacc))
  n = qpos.shape[0]
  if qpos.shape != (n, model.nq) or qvel.shape != (n, model.nv) or qacc.shape != (n, model.nv):
    raise InputError(f"qpos/qvel/qacc: expected shapes ({n}, {model.nq}), ({n}, {model.nv}), ({n}, {model.nv}); "
                     f"got {qpos.shape}, {qvel.shape}, {qacc.shape}")
  data = data or mujoco.MjData(model)
  torques = np.empty((n, model.nv))
  for k in range(n):
    data.qpos[:], data.qvel[:], data.qacc[:] = qpos[k], qvel[k], qacc[k]
    mujoco.mj_inverse(model, data)
    torques[k] = data.qfrc_inverse
  if external is not None:
    torques -= np.asarray(external, dtype=float).reshape(n, model.nv)
  return torques
