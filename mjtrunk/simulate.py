"""Closed-loop forward simulation: feed-forward plan + delayed spindle reflex (methods §7-8).

A *plan* is a :class:`~mjtrunk.trajectory.Trajectory` with its feed-forward
activations ``(n_frames, 18)`` (static optimisation of the planned torques).
:func:`simulate` runs it forward in MuJoCo from the plan's initial state:

* physics step ``timestep_s`` (default 1 ms) with the model's integrator
  (``implicitfast``: semi-implicit Euler with the velocity derivatives of the
  actuator forces treated implicitly); ``euler`` and ``implicit`` may be
  chosen. Each step is ``mj_step1`` (position, velocity, sensors) -> reflex ->
  ``mj_step2`` (actuation, acceleration, integration), so the reflex runs
  inside every physics step;
* feed-forward activation linearly interpolated from the plan's frames at the
  step instants ``t_k = k dt`` (see *Decision: feed-forward instants*);
* reflex (:mod:`mjtrunk.spindle`) from the muscles' length and velocity
  sensors delayed natively by MuJoCo (``mjData.history``), compared with the
  planned lengths and velocities at the delayed instant ``t_k - delay``
  (before t = 0: the initial posture, at rest);
* muscle command ``ff + fb``; MuJoCo clamps it to the control range [0, 1]
  (the recorded ``total_activation`` is the clamped value);
* optional first-order activation dynamics (``activation_dynamics=True``:
  MuJoCo ``dyntype="muscle"``, 10/40 ms; the activation state starts at the
  first feed-forward value);
* any number of :class:`Perturbation` s: a moment (N m, pelvis = world frame;
  flexion is +y) on the trunk through ``xfrc_applied``, acting on the steps
  ``k`` with ``start <= t_k < start + duration`` (step indices rounded from the
  times), i.e. exactly on ``[start, start + duration)``.

Divergence (a non-finite state, the ball joint's range reached, or a MuJoCo
warning such as an unstable acceleration) is checked every
``CHECK_EVERY_STEPS`` steps and reported with the time of the first bad step;
the run then stops and the result holds the steps before it.

Decisions:
  * Errors are actual - planned Cardan *flexion* angle and rate (positive =
    further into flexion / flexing faster than planned).
  * Feed-forward instants: with semi-implicit Euler, the activation applied
    on ``[t_k, t_k+1)`` from the plan value at ``t_k`` reproduces the plan's
    acceleration at ``t_k`` exactly at the plan's state (inverse and forward
    models agree); see ``tests/test_simulate.py`` for the tracking error this
    gives (``FEEDFORWARD_OFFSET_STEPS`` documents the choice).
  * Outputs on the state grid have ``n_steps + 1`` rows (t_0..t_n); per-step
    quantities (activations, forces, loads, stability, external moment) have
    ``n_steps`` rows, the values used on ``[t_k, t_k+1)`` at the state ``t_k``.
  * ``realtime_factor`` = simulated time / wall time of the step loop alone
    (post-processing of loads and stability excluded; ``wall_time_s`` holds
    both).

What the model shows (2026-12-13; spindle constants calibrated once, see
:mod:`mjtrunk.spindle`; RMS flexion-angle error over the 1 s run, rad):

  Case 4 (15 ms):  G_s = 0: 0.181 (final +0.331: the trunk keeps falling
  forward), 100: 0.00206, 150: 0.00173, 200: 0.00204, 600: 0.00501.
  Case 5 (G_s = 150): 0 ms: 0.00119, 15 ms: 0.00173, 30 ms: 0.0793 (growing
  oscillation, final -0.198); 45 ms: 0.051, 50 ms: 0.046, 60 ms: 0.129.

  As in the paper: without spindles an error remains (here it grows, the
  plant being an unstable inverted pendulum); gains above ~150 make the error
  larger (600 gives 2.9x the error of 150); longer delay gives larger error
  (0 < 15 << 30 ms; not strictly monotonic beyond 30 ms). The 150 optimum is
  the calibration target, not a prediction. Differences: the velocity term
  ``|de|**0.3`` has unbounded slope at zero, so the reflex also reacts to the
  tiny tracking errors of the unperturbed run: at G_s = 150 / 15 ms without
  perturbation the feedback saturates (0.35) in bursts and the RMS error is
  0.0023 rad (vs 0.0002 without reflex); with G_s = 600 the velocity error
  reaches 0.18 rad/s before the perturbation. With first-order activation
  dynamics the direct-activation feed-forward lags: 0.18 rad final error
  without reflex and no perturbation.
"""

from __future__ import annotations

import dataclasses
import functools
import time as _time
from typing import Sequence

import mujoco
import numpy as np

from mjtrunk import spindle
from mjtrunk.errors import InputError, NumericalError
from mjtrunk.model import TrunkModel, cardan_to_ball, quat_to_cardan
from mjtrunk.trajectory import Trajectory

CHECK_EVERY_STEPS = 50
"""Divergence is checked at this stride (the reported time is still the first bad step)."""
FEEDFORWARD_OFFSET_STEPS = 0.0
"""Feed-forward for the step [t_k, t_k+1) is sampled at t_k + offset * dt."""
INTEGRATORS = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "euler": mujoco.mjtIntegrator.mjINT_EULER}
_STATE_SPEC = (mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
               | mujoco.mjtState.mjSTATE_ACT)

METRIC_KEYS = ("final_angle_error_rad", "final_velocity_error_rad_s", "max_abs_angle_error_rad",
               "rms_angle_error_rad", "peak_feedback_activation", "peak_compression_n", "diverged",
               "realtime_factor")


# --------------------------------------------------------------------------
# Inputs.
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Perturbation:
  """An external moment on the trunk.

  Attributes:
    moment_nm: ``(3,)`` moment in the pelvis (= world) frame, N m; flexion +y.
    start_s: onset, s.
    duration_s: duration, s; it acts on ``[start_s, start_s + duration_s)``.
  """

  moment_nm: tuple[float, float, float]
  start_s: float
  duration_s: float

  def __post_init__(self):
    moment = np.asarray(self.moment_nm, dtype=float)
    if moment.shape != (3,) or not np.all(np.isfinite(moment)):
      raise InputError(f"perturbation moment_nm: expected 3 finite values in N m, got {self.moment_nm!r}")
    if not np.isfinite(self.start_s) or self.start_s < 0:
      raise InputError(f"perturbation start_s: expected a time >= 0 in s, got {self.start_s!r}")
    if not np.isfinite(self.duration_s) or self.duration_s < 0:
      raise InputError(f"perturbation duration_s: expected a duration >= 0 in s, got {self.duration_s!r}")
    object.__setattr__(self, "moment_nm", tuple(float(v) for v in moment))


def flexion_perturbation(moment_nm: float = 30.0, start_s: float = 0.15, duration_s: float = 0.07) -> Perturbation:
  """A flexion moment (about +y), the paper's default: 30 N m at 0.15 s for 0.07 s."""
  return Perturbation((0.0, float(moment_nm), 0.0), float(start_s), float(duration_s))


PAPER_PERTURBATION = flexion_perturbation()


@dataclasses.dataclass(frozen=True)
class Plan:
  """What :func:`simulate` runs: a trajectory and its feed-forward activations.

  Attributes:
    trajectory: the planned movement.
    feedforward: ``(n_frames, n_muscles)`` activations on the trajectory's frames, 0..1.
  """

  trajectory: Trajectory
  feedforward: np.ndarray

  def __post_init__(self):
    ff = np.asarray(self.feedforward, dtype=float)
    n = self.trajectory.n_frames
    if ff.ndim != 2 or ff.shape[0] != n:
      raise InputError(f"feedforward: expected shape ({n}, n_muscles), got {ff.shape}")
    if not np.all(np.isfinite(ff)):
      raise InputError("feedforward: activations must be finite")
    object.__setattr__(self, "feedforward", ff)


# --------------------------------------------------------------------------
# Results.
# --------------------------------------------------------------------------

@dataclasses.dataclass
class SimulationResult:
  """A closed-loop run. ``n`` = number of physics steps completed.

  State grid, ``(n + 1, ...)``: ``times_s``, ``qpos`` (4), ``qvel`` (3, trunk
  frame, rad/s), ``angles_rad`` / ``rates_rad_s`` (Cardan, 3),
  ``planned_angles_rad`` / ``planned_rates_rad_s`` (3), ``angle_error_rad`` /
  ``velocity_error_rad_s`` (flexion, actual - planned).

  Per step, ``(n, ...)`` (values used on ``[t_k, t_k+1)``):
  ``feedforward`` / ``feedback`` / ``total_activation`` (muscle command, 18),
  ``activation`` (the actuator's activation: the command, or the first-order
  state with activation dynamics), ``muscle_force_n`` (tension >= 0, 18),
  ``external_moment_nm`` (3, world frame), ``reaction_n`` (L5/S1 reaction on the
  trunk in the trunk frame: compression, anterior shear, lateral shear; NaN
  when not computed), ``stability_eigenvalue`` (lambda_min of the joint
  Hessian, N m/rad; NaN when not computed).
  """

  times_s: np.ndarray
  qpos: np.ndarray
  qvel: np.ndarray
  angles_rad: np.ndarray
  rates_rad_s: np.ndarray
  planned_angles_rad: np.ndarray
  planned_rates_rad_s: np.ndarray
  angle_error_rad: np.ndarray
  velocity_error_rad_s: np.ndarray
  feedforward: np.ndarray
  feedback: np.ndarray
  total_activation: np.ndarray
  activation: np.ndarray
  muscle_force_n: np.ndarray
  external_moment_nm: np.ndarray
  reaction_n: np.ndarray
  stability_eigenvalue: np.ndarray
  muscle_names: tuple[str, ...]
  diverged: bool = False
  divergence_time_s: float | None = None
  divergence_reason: str | None = None
  loop_wall_time_s: float = float("nan")
  wall_time_s: float = float("nan")
  settings: dict = dataclasses.field(default_factory=dict)

  @property
  def n_steps(self) -> int:
    return self.feedback.shape[0]

  @property
  def realtime_factor(self) -> float:
    """Simulated time / wall time of the step loop."""
    simulated = self.times_s[-1] - self.times_s[0]
    return float(simulated / self.loop_wall_time_s) if self.loop_wall_time_s > 0 else float("nan")

  def metrics(self) -> dict:
    """The summary the CLI prints; keys are :data:`METRIC_KEYS`."""
    err, verr = self.angle_error_rad, self.velocity_error_rad_s
    compression = self.reaction_n[:, 0] if self.reaction_n.size else np.array([np.nan])
    return {
        "final_angle_error_rad": float(err[-1]),
        "final_velocity_error_rad_s": float(verr[-1]),
        "max_abs_angle_error_rad": float(np.max(np.abs(err))),
        "rms_angle_error_rad": float(np.sqrt(np.mean(err**2))),
        "peak_feedback_activation": float(self.feedback.max()) if self.feedback.size else 0.0,
        "peak_compression_n": float(np.max(compression)) if np.any(np.isfinite(compression)) else float("nan"),
        "diverged": bool(self.diverged),
        "realtime_factor": self.realtime_factor,
    }

  def time_series(self) -> dict[str, np.ndarray]:
    """A tidy per-step table (column -> ``(n,)`` array): one row per step ``t_k``."""
    n = self.n_steps
    cols = {
        "time_s": self.times_s[:n],
        "flexion_rad": self.angles_rad[:n, 0],
        "planned_flexion_rad": self.planned_angles_rad[:n, 0],
        "angle_error_rad": self.angle_error_rad[:n],
        "flexion_rate_rad_s": self.rates_rad_s[:n, 0],
        "velocity_error_rad_s": self.velocity_error_rad_s[:n],
        "external_flexion_moment_nm": self.external_moment_nm[:, 1],
        "compression_n": self.reaction_n[:, 0],
        "anterior_shear_n": self.reaction_n[:, 1],
        "lateral_shear_n": self.reaction_n[:, 2],
        "stability_eigenvalue_nm_rad": self.stability_eigenvalue,
    }
    for j, name in enumerate(self.muscle_names):
      cols[f"{name}_ff"] = self.feedforward[:, j]
      cols[f"{name}_fb"] = self.feedback[:, j]
      cols[f"{name}_force_n"] = self.muscle_force_n[:, j]
    return cols


# --------------------------------------------------------------------------
# Plans.
# --------------------------------------------------------------------------

def feedforward_activations(trajectory: Trajectory, model: mujoco.MjModel | None = None, **options) -> np.ndarray:
  """Feed-forward activations ``(n_frames, n_muscles)`` of a trajectory by static optimisation.

  :func:`mjtrunk.activation.static_optimization` of the planned torques
  (``options`` are passed on, e.g. ``stability_constraint=True``).

  Raises:
    NumericalError: a frame's torque or stability demand is infeasible.
  """
  from mjtrunk.activation import static_optimization
  result = static_optimization(TrunkModel(model) if model is not None else TrunkModel(), trajectory, **options)
  if result.infeasible:
    raise NumericalError("feed-forward: static optimisation infeasible", result.first_infeasible_time_s)
  return np.asarray(result.activations, dtype=float)


def make_plan(cost: str = "min_jerk", target=(np.pi / 3, 0.0, 0.0), duration_s: float = 1.0,
              start=(0.0, 0.0, 0.0), model: mujoco.MjModel | None = None, **activation_options) -> Plan:
  """Plan a movement with a named cost and its feed-forward activations.

  :func:`mjtrunk.trajectory.optimize` (1 ms grid) then
  :func:`feedforward_activations`. The default is the paper's: minimum jerk,
  upright to 60 deg flexion in 1 s.
  """
  from mjtrunk.trajectory import optimize
  trajectory = optimize(cost, start, target, duration_s, model=model)
  return Plan(trajectory, feedforward_activations(trajectory, model, **activation_options))


# --------------------------------------------------------------------------
# The simulation.
# --------------------------------------------------------------------------

@functools.lru_cache(maxsize=16)
def _compiled(n_delay: int, timestep_s: float, activation_dynamics: bool, integrator: str,
              model_options: tuple = ()):
  from mjtrunk.model import load_spec
  spec = load_spec(activation_dynamics=activation_dynamics, **dict(model_options))
  spindle.add_sensor_delay(spec, n_delay * timestep_s, timestep_s)
  spec.option.integrator = INTEGRATORS[integrator]
  return spec.compile()


def model_for(delay_s: float = 0.015, timestep_s: float = 0.001, activation_dynamics: bool = False,
              integrator: str = "implicitfast", **model_options) -> mujoco.MjModel:
  """The (cached) compiled model with delayed muscle sensors. Do not modify it.

  ``model_options`` go to :func:`mjtrunk.model.load_spec` (``body_mass_kg``,
  ``hand_load_kg``, ``hand_load_position_m``); the plan must have been made
  with the same options.
  """
  if integrator not in INTEGRATORS:
    raise InputError(f"integrator: expected one of {', '.join(INTEGRATORS)}, got {integrator!r}")
  n = spindle.delay_steps(delay_s, timestep_s)
  options = tuple(sorted((k, tuple(v) if isinstance(v, (list, np.ndarray)) else v)
                         for k, v in model_options.items() if v is not None))
  return _compiled(n, float(timestep_s), bool(activation_dynamics), integrator, options)


def _hermite(t_frames, values, derivs, t):
  """Cubic Hermite interpolation of ``values (n, d)`` with ``derivs`` at times ``t`` (clamped)."""
  t = np.clip(t, t_frames[0], t_frames[-1])
  i = np.clip(np.searchsorted(t_frames, t, side="right") - 1, 0, len(t_frames) - 2)
  h = (t_frames[i + 1] - t_frames[i])[:, None]
  s = ((t - t_frames[i]) / (t_frames[i + 1] - t_frames[i]))[:, None]
  h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
  h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
  return h00 * values[i] + h10 * h * derivs[i] + h01 * values[i + 1] + h11 * h * derivs[i + 1]


def _interp_rows(t_frames, values, t):
  """Linear interpolation of ``values (n, d)`` at times ``t`` (held beyond the ends)."""
  t = np.clip(t, t_frames[0], t_frames[-1])
  i = np.clip(np.searchsorted(t_frames, t, side="right") - 1, 0, len(t_frames) - 2)
  s = ((t - t_frames[i]) / (t_frames[i + 1] - t_frames[i]))[:, None]
  return (1 - s) * values[i] + s * values[i + 1]


def cardan_rates(angles, qvel) -> np.ndarray:
  """Cardan-angle rates ``(n, 3)`` from angles ``(n, 3)`` and trunk-frame angular velocity ``(n, 3)``.

  Inverts ``omega = u1 flex' + u2 lat' + e_z twist'`` of
  :func:`mjtrunk.model.cardan_to_ball`, with ``u1 = (s cos(lat), c cos(lat),
  -sin(lat))``, ``u2 = (c, -s, 0)``, ``c, s = cos, sin(twist)``.
  """
  angles, w = np.asarray(angles, float), np.asarray(qvel, float)
  lat, twist = angles[..., 1], angles[..., 2]
  c, s = np.cos(twist), np.sin(twist)
  flex_rate = (s * w[..., 0] + c * w[..., 1]) / np.cos(lat)
  lat_rate = c * w[..., 0] - s * w[..., 1]
  twist_rate = w[..., 2] + np.sin(lat) * flex_rate
  return np.stack([flex_rate, lat_rate, twist_rate], -1)


def _desired_kinematics(model, qpos, qvel) -> tuple[np.ndarray, np.ndarray]:
  """Tendon lengths and velocities ``(n, nu)`` along states ``qpos (n, 4)``, ``qvel (n, 3)``."""
  data = mujoco.MjData(model)
  tid = np.array([model.actuator_trnid[i, 0] for i in range(model.nu)])
  n = qpos.shape[0]
  lengths, velocities = np.empty((n, model.nu)), np.empty((n, model.nu))
  for k in range(n):
    data.qpos[:], data.qvel[:] = qpos[k], qvel[k]
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)
    lengths[k] = data.ten_length[tid]
    velocities[k] = data.ten_velocity[tid]
  return lengths, velocities


def _planned_on_grid(plan: Plan, model, timestep_s: float, n: int):
  """Planned angles, rates, qpos, qvel ``(n + 1, .)`` and muscle lengths/velocities ``(n, nu)`` on the step grid.

  Cached on the plan object per ``(timestep_s, n)`` (a plan is immutable), so
  sweeps over gain or delay pay for the planned kinematics once.
  """
  cache = plan.__dict__.setdefault("_grid_cache", {})
  key = (float(timestep_s), int(n))
  if key not in cache:
    traj = plan.trajectory
    t_abs = float(traj.times_s[0]) + np.arange(n + 1) * timestep_s
    angles = _hermite(traj.times_s, traj.angles_rad, traj.rates_rad_s, t_abs)
    rates = _hermite(traj.times_s, traj.rates_rad_s, traj.accelerations_rad_s2, t_abs)
    qpos, qvel, _ = cardan_to_ball(angles, rates)
    lengths, velocities = _desired_kinematics(model, qpos[:n], qvel[:n])
    for a in (t_abs, angles, rates, qpos, qvel, lengths, velocities):
      a.setflags(write=False)
    cache.clear()  # keep one grid
    cache[key] = (t_abs, angles, rates, qpos, qvel, lengths, velocities)
  return cache[key]


def simulate(plan: Plan, *, reflex: bool = True, gain: float | None = None, delay_s: float = 0.015,
             perturbations: Sequence[Perturbation] = (), timestep_s: float = 0.001,
             duration_s: float | None = None, activation_dynamics: bool = False,
             integrator: str = "implicitfast", params: spindle.SpindleParams | None = None,
             compute_loads: bool = True, compute_stability: bool = True,
             model_options: dict | None = None, stability_q: float = 4.0) -> SimulationResult:
  """Run a plan forward in MuJoCo with feed-forward + delayed spindle feedback.

  Args:
    plan: trajectory and feed-forward activations.
    reflex: spindle feedback on/off.
    gain: spindle gain ``G_s`` (paper's scale); default ``params.gain`` (150).
    delay_s: sensing-to-activation delay, s (a whole number of steps; 0 = same step).
    perturbations: external moments (see :class:`Perturbation`).
    timestep_s: physics step, s.
    duration_s: simulated time, s (default the plan's duration; beyond the
      plan the last feed-forward and the final posture are held).
    activation_dynamics: first-order muscle activation dynamics.
    integrator: ``implicitfast`` (the model's), ``implicit`` or ``euler``.
    params: reflex constants (default the calibrated ones); ``gain`` overrides its gain.
    compute_loads: compute the L5/S1 reaction per step (post-processing).
    compute_stability: compute lambda_min of the joint Hessian per step.
    stability_q: Bergmark's q for that Hessian (the paper's 4 by default).
    model_options: body-mass scaling and hand load for the model (see
      :func:`model_for`); they must match the model the plan was made with.

  Returns:
    A :class:`SimulationResult`; divergence is reported in it (``diverged``,
    ``divergence_time_s``, ``divergence_reason``), not raised.
  """
  wall0 = _time.perf_counter()
  traj = plan.trajectory
  if gain is not None and not (np.isfinite(gain) and gain >= 0):
    raise InputError(f"gain: expected a spindle gain >= 0, got {gain!r}")
  params = params or spindle.SpindleParams()
  if gain is not None:
    params = dataclasses.replace(params, gain=float(gain))
  model = model_for(delay_s, timestep_s, activation_dynamics, integrator, **(model_options or {}))
  nu = model.nu
  if plan.feedforward.shape[1] != nu:
    raise InputError(f"feedforward: expected {nu} muscles, got {plan.feedforward.shape[1]}")
  n_delay = spindle.delay_steps(delay_s, timestep_s)
  t0 = float(traj.times_s[0])
  duration = traj.duration_s if duration_s is None else float(duration_s)
  if not np.isfinite(duration) or duration <= 0:
    raise InputError(f"duration_s: expected a positive duration in s, got {duration_s!r}")
  n = int(round(duration / timestep_s))
  k_idx = np.arange(n + 1)
  t_abs, planned_angles, planned_rates, p_qpos, p_qvel, lengths_d, velocities_d = _planned_on_grid(
      plan, model, timestep_s, n)
  ff = np.clip(_interp_rows(traj.times_s, plan.feedforward, t_abs[:n] + FEEDFORWARD_OFFSET_STEPS * timestep_s),
               0.0, 1.0)
  ff = np.ascontiguousarray(ff)

  data = mujoco.MjData(model)
  tm_l0 = TrunkModel(model).l0_m
  use_reflex = bool(reflex)
  if use_reflex:
    src = np.maximum(k_idx[:n] - n_delay, 0)
    reflex_fn = spindle.Reflex(model, data, lengths_d[src], velocities_d[src], tm_l0, params)
  feedback = np.zeros((n, nu))
  forces = np.empty((n, nu))
  state_size = mujoco.mj_stateSize(model, _STATE_SPEC)
  states = np.empty((n + 1, state_size))

  # Perturbation events: (step, moment) changes, applied before mj_step2.
  trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
  moments = np.zeros((n, 3))
  for p in perturbations:
    if not isinstance(p, Perturbation):
      raise InputError("perturbations: expected Perturbation objects")
    k0 = int(round((p.start_s - t0) / timestep_s))
    k1 = int(round((p.start_s + p.duration_s - t0) / timestep_s))
    moments[max(k0, 0):max(min(k1, n), 0)] += p.moment_nm
  change = np.flatnonzero(np.any(np.diff(np.vstack([np.zeros(3), moments]), axis=0) != 0, axis=1))
  events = [(int(k), moments[k].copy()) for k in change] + [(n + 1, None)]

  # Initial state: the plan's start, history = at rest there.
  mujoco.mj_resetData(model, data)
  data.time = t0
  data.qpos[:] = p_qpos[0]
  data.qvel[:] = p_qvel[0]
  if model.na:
    data.act[:] = ff[0]
  mujoco.mj_forward(model, data)
  spindle.reset_history(model, data)
  mujoco.mj_getState(model, data, states[0], _STATE_SPEC)

  step1, step2, get_state = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_getState
  ctrl, force, xfrc = data.ctrl, data.actuator_force, data.xfrc_applied[trunk, 3:6]
  add = np.add
  next_event, ev = events[0][0], 0
  diverged, reason, bad_step = False, None, None
  loop0 = _time.perf_counter()
  k = 0
  while k < n:
    stop = min(k + CHECK_EVERY_STEPS, n)
    for k in range(k, stop):
      step1(model, data)
      if use_reflex:
        fb = reflex_fn(k, feedback[k])
        add(fb, ff[k], out=ctrl)
      else:
        ctrl[:] = ff[k]
      if k == next_event:
        xfrc[:] = events[ev][1]
        ev += 1
        next_event = events[ev][0]
      step2(model, data)
      forces[k] = force
      get_state(model, data, states[k + 1], _STATE_SPEC)
    k = stop
    bad = _check(model, data, states, stop)
    if bad is not None:
      diverged, (bad_step, reason) = True, bad
      break
  loop_wall = _time.perf_counter() - loop0
  mujoco.mj_resetData(model, data)  # leave no perturbation behind in the cached model's data

  n_done = n if not diverged else max(bad_step - 1, 0)
  states = states[:n_done + 1]
  qpos = states[:, 1:1 + model.nq]
  qvel = states[:, 1 + model.nq:1 + model.nq + model.nv]
  act = states[:n_done, 1 + model.nq + model.nv:] if model.na else None
  angles = quat_to_cardan(qpos)
  rates = cardan_rates(angles, qvel)
  ffd, fbd = ff[:n_done], feedback[:n_done]
  total = np.clip(ffd + fbd, 0.0, 1.0)
  result = SimulationResult(
      times_s=t_abs[:n_done + 1], qpos=qpos, qvel=qvel, angles_rad=angles, rates_rad_s=rates,
      planned_angles_rad=planned_angles[:n_done + 1], planned_rates_rad_s=planned_rates[:n_done + 1],
      angle_error_rad=angles[:, 0] - planned_angles[:n_done + 1, 0],
      velocity_error_rad_s=rates[:, 0] - planned_rates[:n_done + 1, 0],
      feedforward=ffd, feedback=fbd, total_activation=total,
      activation=act if act is not None else total, muscle_force_n=-forces[:n_done],
      external_moment_nm=moments[:n_done], reaction_n=np.full((n_done, 3), np.nan),
      stability_eigenvalue=np.full(n_done, np.nan),
      muscle_names=tuple(model.actuator(i).name for i in range(nu)),
      diverged=diverged, divergence_time_s=float(t_abs[bad_step]) if diverged else None,
      divergence_reason=reason, loop_wall_time_s=loop_wall,
      settings={"reflex": use_reflex, "gain": params.gain, "delay_s": n_delay * timestep_s,
                "timestep_s": timestep_s, "integrator": integrator, "activation_dynamics": activation_dynamics,
                "velocity_gain": params.velocity_gain, "rate_to_activation": params.rate_to_activation,
                "perturbations": [dataclasses.asdict(p) for p in perturbations], "cost": traj.cost,
                "stability_q": float(stability_q)})
  if compute_loads or compute_stability:
    _post_process(model, result, compute_loads, compute_stability, stability_q)
  result.wall_time_s = _time.perf_counter() - wall0
  return result


def _check(model, data, states, upto) -> tuple[int, str] | None:
  """First bad state index in ``states[:upto + 1]`` and why, or None."""
  last = states[upto]
  warned = [i for i in range(len(data.warning)) if data.warning[i].number > 0]
  if np.all(np.isfinite(last)) and not warned:
    limit = model.jnt_range[0, 1] if model.jnt_limited[0] else np.inf
    w = np.abs(states[max(upto - CHECK_EVERY_STEPS, 0):upto + 1, 1])
    if np.all(2 * np.arccos(np.minimum(w, 1.0)) < limit):
      return None
  start = max(upto - CHECK_EVERY_STEPS, 0)
  seg = states[start:upto + 1]
  dt = model.opt.timestep
  for j in range(1, seg.shape[0]):
    row = seg[j]
    if not np.all(np.isfinite(row)):
      return start + j, "non-finite state"
    if row[0] < seg[j - 1][0] + 0.5 * dt:  # MuJoCo reset the data after a bad acceleration
      names = [mujoco.mjtWarning(i).name for i in warned]
      return start + j, f"MuJoCo warning {', '.join(names) or 'reset'}"
    if model.jnt_limited[0]:
      angle = 2 * np.arccos(min(abs(row[1]), 1.0))
      if angle >= model.jnt_range[0, 1]:
        return start + j, f"joint range reached ({angle:.3f} rad)"
  if warned:
    names = [mujoco.mjtWarning(i).name for i in warned]
    return upto, f"MuJoCo warning {', '.join(names)}"
  return None


def _post_process(model, result: SimulationResult, loads: bool, stability: bool, q: float = 4.0) -> None:
  """L5/S1 reaction and lambda_min per step, from the recorded states, commands and forces.

  At each step ``k`` (state ``t_k``): the reaction ``R = m a_com - sum F_i - m g``
  in the trunk frame with the muscle force vectors of
  :func:`mjtrunk.inverse.muscle_force_vectors` for the tensions MuJoCo applied
  on that step, and ``a_com`` from the angular acceleration the integrator
  actually produced, ``(qvel_k+1 - qvel_k) / dt`` (trunk frame); the
  perturbation is a pure moment and adds no force. ``lambda_min`` of the
  paper's first-order joint Hessian (:func:`mjtrunk.stability.lambda_min_at_tensions`,
  Bergmark ``q``, 4 by default) at the actual lengths and the tensions MuJoCo applied (so
  activation dynamics and the force-velocity effect are included).
  """
  from mjtrunk import inverse
  from mjtrunk import stability as _stability
  tm = TrunkModel(model)
  d = tm.data
  n = result.n_steps
  if n == 0:
    return
  dt = result.settings["timestep_s"]
  mass = float(model.body_subtreemass[tm.trunk_id])
  rot = np.empty((n, 3, 3))
  muscle_sum = np.empty((n, 3))  # world frame
  com = None
  for k in range(n):
    d.qpos[:] = result.qpos[k]
    mujoco.mj_fwdPosition(model, d)
    rot[k] = d.xmat[tm.trunk_id].reshape(3, 3)
    if com is None:  # COM of the rigid trunk subtree in the trunk frame
      com = rot[k].T @ (d.subtree_com[tm.trunk_id] - d.xpos[tm.trunk_id])
    if loads:
      forces, _ = inverse.muscle_force_vectors(tm, result.muscle_force_n[k])
      muscle_sum[k] = forces.sum(axis=0)
  if stability:  # H at the tensions MuJoCo applied on each step
    result.stability_eigenvalue[:] = _stability.lambda_min_at_tensions(tm, result.qpos[:n], result.muscle_force_n,
                                                                       q=q)
  if loads:
    w = result.qvel[:n]
    dw = np.diff(result.qvel, axis=0) / dt
    c = np.broadcast_to(com, w.shape)
    a_com = np.cross(dw, c) + np.cross(w, np.cross(w, c))
    to_trunk = lambda v: np.einsum("kji,kj->ki", rot, v)  # noqa: E731  R^T v
    r = mass * a_com - to_trunk(muscle_sum) - mass * to_trunk(np.broadcast_to(model.opt.gravity, w.shape))
    result.reaction_n[:] = r[:, [2, 0, 1]]


# --------------------------------------------------------------------------
# The paper's Cases 4 and 5.
# --------------------------------------------------------------------------

CASE4_GAINS = (0.0, 100.0, 150.0, 200.0, 600.0)
CASE5_DELAYS_S = (0.0, 0.015, 0.030)


@dataclasses.dataclass
class Sweep:
  """Runs that differ in one setting.

  Attributes:
    varied: the setting's name (``"gain"`` or ``"delay_s"``).
    values: the values, in order.
    results: one :class:`SimulationResult` per value.
    rows: the tidy summary table: one dict per run with ``varied``'s value,
      the :data:`METRIC_KEYS` and ``rms_velocity_error_rad_s``.
  """

  varied: str
  values: tuple
  results: list
  rows: list

  def time_series(self) -> list[dict]:
    """Long-format table: one row per (value, step) with time, angle and velocity errors."""
    out = []
    for value, r in zip(self.values, self.results):
      for t, e, v in zip(r.times_s, r.angle_error_rad, r.velocity_error_rad_s):
        out.append({self.varied: value, "time_s": float(t), "angle_error_rad": float(e),
                    "velocity_error_rad_s": float(v)})
    return out


def sweep(plan: Plan, varied: str, values, **simulate_kwargs) -> Sweep:
  """Simulate ``plan`` once per value of ``varied`` (a :func:`simulate` keyword)."""
  if varied not in ("gain", "delay_s"):
    raise InputError(f"varied: expected 'gain' or 'delay_s', got {varied!r}")
  results, rows = [], []
  for value in values:
    r = simulate(plan, **{**simulate_kwargs, varied: value})
    row = {varied: float(value), **r.metrics(),
           "rms_velocity_error_rad_s": float(np.sqrt(np.mean(r.velocity_error_rad_s**2)))}
    results.append(r)
    rows.append(row)
  return Sweep(varied, tuple(float(v) for v in values), results, rows)


def case4(plan: Plan | None = None, gains=CASE4_GAINS, delay_s: float = 0.015,
          perturbations: Sequence[Perturbation] = (PAPER_PERTURBATION,), **simulate_kwargs) -> Sweep:
  """Case 4: spindle-gain sweep at 15 ms under the paper's perturbation (min-jerk plan)."""
  plan = plan or make_plan("min_jerk")
  return sweep(plan, "gain", gains, delay_s=delay_s, perturbations=perturbations, **simulate_kwargs)


def case5(plan: Plan | None = None, delays_s=CASE5_DELAYS_S, gain: float = 150.0,
          perturbations: Sequence[Perturbation] = (PAPER_PERTURBATION,), **simulate_kwargs) -> Sweep:
  """Case 5: delay sweep at G_s = 150 under the paper's perturbation (min-jerk plan)."""
  plan = plan or make_plan("min_jerk")
  return sweep(plan, "delay_s", delays_s, gain=gain, perturbations=perturbations, **simulate_kwargs)
