"""Joint stiffness and the stability of the trunk's equilibrium (methods §6).

The movement is treated as a sequence of equilibria (equilibrium-point
hypothesis); each must be a minimum of the potential

    P(q) = sum_i  integral T_i dl_i  +  P_gravity(q)  (+ external loads),

with ``T_i >= 0`` the tension of muscle ``i`` and ``l_i`` its musculotendon
length. Everything here is expressed in the ball joint's DoF coordinates: a
small rotation vector ``dq`` about the *trunk* axes, ``R -> R exp([dq]x)``
(MuJoCo's ``qvel`` convention). In these coordinates

    H = d2P/dq2 = sum_i k_i r_i r_i^T  (+ sum_i T_i d2l_i/dq2)  +  H_g  (+ H_load),

with ``r_i = dl_i/dq`` (a row of MuJoCo's ``actuator_moment``) and Bergmark's
muscle stiffness ``k_i = q T_i / l_i`` (Bergmark 1989; ``q`` dimensionless,
literature 4-40). The joint is stable iff ``lambda_min(H) >= eps``; the paper's
statement "K negative definite" is the same with ``K = -H``.

Gravity: ``P_g = m g e_z^T R c`` (``c`` the COM in the trunk frame). Expanding
``R exp([dq]x)`` to second order gives

    H_g = m g [ (g_b c^T + c g_b^T) / 2 - (g_b . c) I ],   g_b = R^T e_z,

i.e. ``-m g h diag(1, 1, 0)`` upright (m g h = 120.2 N m/rad) and
``H_g,yy = -m g h cos(theta)`` in a planar flexion ``theta``. A load of mass
``m_load`` held at a trunk point ``p`` adds the same term with ``c = p``.

Muscle tension is affine in activation, ``T_i = -(gain_i a_i + bias_i)``
(MuJoCo's gain/bias, both <= 0), so the Hessian is affine in activation:

    H(a) = H_const + sum_i a_i H_i,
    H_i = -gain_i (q / l_i r_i r_i^T [+ S_i]),
    H_const = H_g + H_load + sum_i -bias_i (q / l_i r_i r_i^T [+ S_i]),

with ``S_i = d2l_i/dq2`` only for the full Hessian. This is what makes the
stability constraint a linear matrix inequality in activation (see
:mod:`mjtrunk.activation`).

Decisions:
  * The paper's first-order stiffness (``stiffness_model="first_order"``, no
    ``S_i`` term) is the default; ``"full"`` adds ``sum_i T_i S_i`` with ``S_i``
    from central differences of the moment-arm rows (step ``FD_STEP_RAD``),
    symmetrised (the exponential-map Hessian is the symmetric part of the
    derivative of ``r_i`` along the three trunk axes).
  * The stiffness ``k_i`` uses the tension at the frame's length *and*
    velocity (the force the muscle actually produces), passive force included.
  * "Minimum required stiffness" (Case 3, Figure 5) is the flexion-axis muscle
    stiffness that cancels gravity with margin ``eps``: ``-H_g,yy - H_load,yy +
    eps`` (N m/rad), compared with the achieved ``sum_i k_i r_iy^2``, where
    ``y`` is the trunk's flexion axis. The scalar criterion ``lambda_min`` of
    the total Hessian (all three axes, couplings included) is reported next
    to it; it is the one the stability constraint enforces.
"""

from __future__ import annotations

import dataclasses
import weakref
from typing import Sequence

import mujoco
import numpy as np

from mjtrunk.errors import InputError
from mjtrunk.model import GRAVITY_M_S2, TrunkModel

DEFAULT_Q = 4.0
"""Bergmark's dimensionless stiffness coefficient, the paper's value for its constrained runs."""
DEFAULT_EPSILON_NM_RAD = 1.0
"""Decision: stability margin eps (N m/rad) in ``lambda_min(H) >= eps``, ~0.8% of m g h."""
FD_STEP_RAD = 1e-5
"""Central-difference step for the second derivative of musculotendon length (full Hessian)."""
STIFFNESS_MODELS = ("first_order", "full")
_CONSTANTS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


@dataclasses.dataclass(frozen=True)
class Load:
  """A mass held at a trunk-fixed point (e.g. a box in the hands).

  Attributes:
    mass_kg: the load's mass, kg (>= 0).
    point_m: ``(3,)`` its position in the trunk frame, m.
  """

  mass_kg: float
  point_m: tuple[float, float, float]


def check_q(q) -> float:
  q = float(q)
  if not np.isfinite(q) or q <= 0:
    raise InputError(f"q: Bergmark stiffness coefficient must be a positive number, got {q}")
  return q


def check_stiffness_model(name: str) -> str:
  if name not in STIFFNESS_MODELS:
    raise InputError(f"stiffness_model: expected one of {', '.join(STIFFNESS_MODELS)}, got {name!r}")
  return name


def _check_loads(loads) -> tuple[Load, ...]:
  out = []
  for load in loads or ():
    if not isinstance(load, Load):
      try:
        mass, point = load
        load = Load(float(mass), tuple(float(p) for p in point))
      except (TypeError, ValueError):
        raise InputError("loads: expected Load(mass_kg, point_m) or (mass_kg, (x, y, z)) pairs") from None
    if not (np.isfinite(load.mass_kg) and load.mass_kg >= 0) or len(load.point_m) != 3:
      raise InputError(f"loads: mass must be >= 0 kg and point a 3-vector in m, got {load}")
    out.append(load)
  return tuple(out)


def gravity_hessian(rotation, com_m, mass_kg: float, gravity_m_s2: float = GRAVITY_M_S2) -> np.ndarray:
  """Hessian of the gravitational potential of a point mass on the trunk, N m/rad, (3, 3).

  Args:
    rotation: ``(3, 3)`` trunk orientation (trunk -> world).
    com_m: ``(3,)`` the mass's position in the trunk frame, m.
    mass_kg: its mass, kg.
    gravity_m_s2: magnitude of gravity (acting along -z).
  """
  rotation = np.asarray(rotation, dtype=float).reshape(3, 3)
  c = np.asarray(com_m, dtype=float)
  g_b = rotation[2]  # R^T e_z: world up in trunk coordinates.
  return mass_kg * gravity_m_s2 * (0.5 * (np.outer(g_b, c) + np.outer(c, g_b)) - (g_b @ c) * np.eye(3))


def body_constants(model: TrunkModel) -> tuple[float, np.ndarray]:
  """``(mass_kg, com_m (3,))`` of the trunk subtree (with any load welded to it), cached on the model."""
  cached = _CONSTANTS.get(model)
  if cached is None or cached[0] is not model.model:
    cached = (model.model, model.mass_kg, model.com_m)
    _CONSTANTS[model] = cached
  return cached[1], cached[2]


def external_hessian(rotation, model: TrunkModel, loads: Sequence[Load] = ()) -> np.ndarray:
  """Gravity Hessian of the trunk subtree plus any extra loads, N m/rad, (3, 3).

  A hand load built into the model (``load_model(hand_load_kg=...)``) is part
  of the subtree mass and COM already; ``loads`` are masses *not* in the model.
  """
  mass, com = body_constants(model)
  h = gravity_hessian(rotation, com, mass)
  for load in _check_loads(loads):
    h = h + gravity_hessian(rotation, load.point_m, load.mass_kg)
  return h


@dataclasses.dataclass(frozen=True)
class HessianTerms:
  """The Hessian of one frame as an affine function of activation.

  ``H(a) = constant + einsum('i,ijk->jk', a, per_activation)``.

  Attributes:
    constant: ``(3, 3)`` gravity + loads + passive-muscle stiffness, N m/rad.
    per_activation: ``(n_muscles, 3, 3)`` stiffness per unit activation, N m/rad.
    gravity: ``(3, 3)`` gravity (+ loads) part alone, N m/rad.
    muscle_unit: ``(n_muscles, 3, 3)`` Hessian per newton of tension, ``q/l r r^T [+ S]``, m/rad.
    moment: ``(n_muscles, 3)`` ``dl/dq`` rows, m/rad.
    lengths_m: ``(n_muscles,)`` musculotendon lengths, m.
  """

  constant: np.ndarray
  per_activation: np.ndarray
  gravity: np.ndarray
  muscle_unit: np.ndarray
  moment: np.ndarray
  lengths_m: np.ndarray

  def __post_init__(self):
    # (n_muscles, 9) view for fast matrix-vector products in the cutting-plane loop.
    object.__setattr__(self, "_flat", np.ascontiguousarray(self.per_activation.reshape(len(self.per_activation), 9)))

  def hessian(self, activations) -> np.ndarray:
    """``H(a)``, N m/rad, (3, 3)."""
    return self.constant + (np.asarray(activations, dtype=float) @ self._flat).reshape(3, 3)

  def cut(self, direction) -> tuple[np.ndarray, float]:
    """``v^T H(a) v = w . a + c``: returns ``(w (n_muscles,), c)`` for unit ``v``."""
    v = np.asarray(direction, dtype=float)
    return self._flat @ np.outer(v, v).ravel(), float(v @ self.constant @ v)


def length_hessians(model: TrunkModel, step: float = FD_STEP_RAD) -> np.ndarray:
  """``d2 l_i / dq2`` at the model's current ``qpos``, m/rad^2, ``(n_muscles, 3, 3)``.

  Central differences of the ``actuator_moment`` rows along the three trunk
  axes, symmetrised. Restores ``qpos`` and the position stage afterwards.
  """
  m, d = model.model, model.data
  q0 = d.qpos.copy()
  out = np.zeros((model.n_muscles, 3, 3))
  for j in range(3):
    rows = []
    for sign in (1.0, -1.0):
      dq = np.zeros(m.nv)
      dq[j] = sign * step
      d.qpos[:] = q0
      mujoco.mj_integratePos(m, d.qpos, dq, 1.0)
      mujoco.mj_fwdPosition(m, d)
      rows.append(model._dense_moment().copy())
    out[:, :, j] = (rows[0] - rows[1]) / (2 * step)
  d.qpos[:] = q0
  mujoco.mj_fwdPosition(m, d)
  return 0.5 * (out + np.swapaxes(out, 1, 2))


def hessian_terms(model: TrunkModel, gain, bias, q: float = DEFAULT_Q, stiffness_model: str = "first_order",
                  loads: Sequence[Load] = ()) -> HessianTerms:
  """Affine Hessian terms at the model's current state (after ``set_state``).

  Args:
    model: a :class:`TrunkModel` whose ``data`` holds the frame's position stage.
    gain, bias: ``(n_muscles,)`` MuJoCo muscle gain and bias at the frame, N (<= 0).
    q: Bergmark coefficient (dimensionless).
    stiffness_model: ``"first_order"`` (paper) or ``"full"`` (adds ``T d2l/dq2``).
    loads: held masses (see :class:`Load`).
  """
  q = check_q(q)
  check_stiffness_model(stiffness_model)
  moment = model._dense_moment().copy()
  lengths = model.data.actuator_length.copy()
  unit = (q / lengths)[:, None, None] * np.einsum("ij,ik->ijk", moment, moment)
  if stiffness_model == "full":
    unit = unit + length_hessians(model)
  grav = external_hessian(model.rotation(), model, loads)
  gain, bias = np.asarray(gain, dtype=float), np.asarray(bias, dtype=float)
  constant = grav + np.einsum("i,ijk->jk", -bias, unit)
  per_act = -gain[:, None, None] * unit
  return HessianTerms(constant, per_act, grav, unit, moment, lengths)


def min_eigen(h) -> tuple[float, np.ndarray]:
  """Smallest eigenvalue (N m/rad) and its unit eigenvector ``(3,)`` of a symmetric (3, 3)."""
  w, v = np.linalg.eigh(0.5 * (np.asarray(h) + np.asarray(h).T))
  return float(w[0]), v[:, 0]


@dataclasses.dataclass(frozen=True)
class StiffnessProfile:
  """Achieved vs required joint stiffness along a movement (Case 3 / Figure 5).

  Attributes:
    times_s: ``(n_frames,)``.
    q: the Bergmark coefficient used.
    achieved_flexion_nm_rad: ``(n_frames,)`` muscle stiffness about the flexion
      axis, ``sum_i k_i r_iy^2`` (+ full-Hessian term if chosen), N m/rad.
    required_flexion_nm_rad: ``(n_frames,)`` ``-H_g,yy (- H_load,yy) + eps``, N m/rad.
    lambda_min_nm_rad: ``(n_frames,)`` smallest eigenvalue of the total Hessian.
    muscle_hessian_nm_rad: ``(n_frames, 3, 3)`` muscle part of ``H``.
    gravity_hessian_nm_rad: ``(n_frames, 3, 3)`` gravity (+ loads) part.
    epsilon_nm_rad: the margin.
    stiffness_model: ``"first_order"`` or ``"full"``.
  """

  times_s: np.ndarray
  q: float
  achieved_flexion_nm_rad: np.ndarray
  required_flexion_nm_rad: np.ndarray
  lambda_min_nm_rad: np.ndarray
  muscle_hessian_nm_rad: np.ndarray
  gravity_hessian_nm_rad: np.ndarray
  epsilon_nm_rad: float
  stiffness_model: str

  @property
  def stable(self) -> np.ndarray:
    """``(n_frames,)`` bool, ``lambda_min >= eps``."""
    return self.lambda_min_nm_rad >= self.epsilon_nm_rad


def stiffness_profile(model: TrunkModel, trajectory, activations, q: float = DEFAULT_Q,
                      stiffness_model: str = "first_order", loads: Sequence[Load] = (),
                      epsilon_nm_rad: float = DEFAULT_EPSILON_NM_RAD) -> StiffnessProfile:
  """Joint stiffness along a movement for given activations, any ``q``.

  Args:
    model: the trunk model.
    trajectory: a :class:`mjtrunk.trajectory.Trajectory` (uses qpos, qvel, times_s).
    activations: ``(n_frames, n_muscles)`` in [0, 1].
    q: Bergmark coefficient; stiffness_model, loads, epsilon_nm_rad: see module doc.
  """
  act = np.asarray(activations, dtype=float)
  n = trajectory.n_frames
  if act.shape != (n, model.n_muscles):
    raise InputError(f"activations: expected shape ({n}, {model.n_muscles}), got {act.shape}")
  achieved, required, lam = np.empty(n), np.empty(n), np.empty(n)
  hm, hg = np.empty((n, 3, 3)), np.empty((n, 3, 3))
  for k in range(n):
    d = model.set_state(trajectory.qpos[k], trajectory.qvel[k])
    gain, bias = model.force_gain_bias(d.actuator_length.copy(), d.actuator_velocity.copy())
    terms = hessian_terms(model, gain, bias, q, stiffness_model, loads)
    h = terms.hessian(act[k])
    hg[k] = terms.gravity
    hm[k] = h - terms.gravity
    achieved[k] = hm[k][1, 1]
    required[k] = -terms.gravity[1, 1] + epsilon_nm_rad
    lam[k] = min_eigen(h)[0]
  return StiffnessProfile(np.asarray(trajectory.times_s, dtype=float).copy(), float(q), achieved, required, lam,
                          hm, hg, float(epsilon_nm_rad), stiffness_model)
