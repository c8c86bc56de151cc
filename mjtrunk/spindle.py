"""Muscle-spindle stretch reflex with a transmission delay (methods §7).

Reflex law (Gielen & Houk 1987 type), per muscle ``i``::

    R_i    = G_s * [ e_i + k_v * sgn(de_i) * |de_i|**0.3 ]_+        firing rate
    a_fb,i = min(0.35, c * R_i)                                    feedback activation
    a_i    = clip(a_ff,i + a_fb,i, 0, 1)                           what the muscle receives

with ``e_i = (l_i - l_d,i) / L0_i`` and ``de_i = (dl_i/dt - dl_d,i/dt) / L0_i``:
the *delayed* sensed musculotendon length and velocity minus the planned
(desired) ones at the same, delayed, instant. Only stretch beyond the plan
excites a muscle (``[.]_+``); shortening silences its reflex.

Decisions:
  * Units: length errors are normalised by the optimal length ``L0`` (strain,
    dimensionless) and velocity errors by ``L0`` too (strain rate, 1/s), so one
    set of constants serves muscles of every size. ``G_s`` keeps the paper's
    scale (0, 100, 150, 200, 600) and is in (impulses/s) per unit strain;
    ``k_v`` has units s^0.3 and ``c`` is activation per (impulse/s).
  * Since ``G_s >= 0`` and ``c >= 0``, ``min(0.35, c [x]_+ G_s)`` equals
    ``clip(c G_s x, 0, 0.35)``; that is what the step loop evaluates.
  * Delay: MuJoCo's native sensor delay (MuJoCo >= 3.5). The model's
    ``<muscle>_length`` (tendonpos) and ``<muscle>_velocity`` (tendonvel)
    sensors get ``nsample = n`` history samples, zero-order-hold
    interpolation, and ``delay = (n - 1/2) dt`` for a delay of ``n`` physics
    steps. Measured (see ``tests/test_spindle.py``): with ``delay = n dt``
    exactly and a history longer than ``n`` samples, the floating-point
    accumulation of ``mjData.time`` makes the read-out one step late from
    about 1 s of simulated time on; with the half-step offset the zero-order
    hold selects the sample taken exactly ``n`` steps earlier at every time
    tested (dt = 0.1..2 ms, n = 1..100, history n..n+2 samples, up to 10 s),
    so native delays do give exact step delays and no ring buffer is needed.
    The history lives in ``mjData.history`` (saved with ``mjSTATE_HISTORY``),
    ``mj_resetData`` clears it, and :func:`reset_history` then fills it with the
    initial lengths and velocities (the body was at rest in its initial
    posture before t = 0). Delay 0 means no history: the reflex uses the
    sensors of the same step.
  * The reflex is evaluated between ``mj_step1`` (positions, velocities,
    sensors of the current state) and ``mj_step2`` (forces, integration), i.e.
    inside every physics step.

Calibration (done once for the whole model; rerun with
``python benchmarks/calibrate_spindle.py``): ``G_s`` and ``c`` enter only as
the product ``g = c G_s``, so for each ``k_v`` on a grid the error is a
function of ``g`` alone. The procedure runs the paper's Case 4 scenario (the
closed-form minimum-jerk flexion 0 -> 60 deg in 1 s, feed-forward from static
optimisation, +30 N m flexion perturbation at 0.15 s for 0.07 s, 15 ms
delay, 1 ms step) and minimises the RMS flexion-angle error over the run with
respect to ``g`` (log-spaced scan, then golden-section refinement); ``k_v`` is
the grid value with the lowest optimal error, and ``c = g* / 150`` places the
optimum at the paper's ``G_s = 150``. See :data:`CALIBRATION` for the numbers
it produced. Nothing is retuned per case, test or figure.

Numbers it produced (2026-12-13): without reflex the RMS angle error is
0.181 rad; the best ``k_v`` lies in a narrow band 0.002-0.004 s^0.3 (optimal
RMS 0.0015 rad at ``k_v = 0.003``, ``g* = 139.7``); a pure length reflex
(``k_v = 0``) reaches only 0.020 rad and ``k_v >= 0.01`` about 0.0024-0.0027
rad. Chosen ``k_v = 0.003 s^0.3``, ``c = 0.93`` (so ``G_s = 150`` is the
optimum). Note that with these constants the "firing rate" is small in
absolute terms (150 x 1 % strain = 1.5 per s): the label impulses/s is
nominal; only ``c R`` (activation) is physical.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import mujoco
import numpy as np

from mjtrunk.errors import InputError

FEEDBACK_SATURATION = 0.35
"""Upper bound of the feedback activation (methods §7)."""
VELOCITY_EXPONENT = 0.3
"""Exponent of the velocity term (Gielen & Houk 1987)."""
LENGTH_SENSOR_SUFFIX = "_length"
VELOCITY_SENSOR_SUFFIX = "_velocity"

# Calibrated constants (see the module docstring and CALIBRATION).
VELOCITY_GAIN_S03 = 0.003
"""k_v, s^0.3: weight of the velocity term relative to strain (calibrated)."""
RATE_TO_ACTIVATION = 0.93
"""c, activation per (impulse/s) (calibrated: g* / 150 = 139.7 / 150, rounded)."""

CALIBRATION = {
    "procedure": "benchmarks/calibrate_spindle.py (see module docstring)",
    "scenario": "Case 4: min jerk 0->60 deg in 1 s, +30 N m flexion at 0.15 s for 0.07 s, 15 ms delay, dt 1 ms",
    "criterion": "RMS flexion-angle error over the run, minimised over g = c G_s per k_v",
    "no_reflex_rms_rad": 0.18140,
    # k_v (s^0.3) -> (g*, RMS error at g*, rad), run of 2026-12-13.
    "scan": {0.0: (32.83, 0.01989), 0.001: (32.73, 0.01505), 0.0015: (260.5, 0.00863),
             0.002: (186.5, 0.00154), 0.0025: (138.7, 0.00160), 0.003: (139.7, 0.00146),
             0.004: (88.62, 0.00173), 0.005: (72.17, 0.00190), 0.007: (59.58, 0.00214),
             0.01: (43.03, 0.00238), 0.03: (15.68, 0.00257), 0.1: (4.885, 0.00264),
             0.3: (1.649, 0.00268), 1.0: (0.4939, 0.00269)},
    "chosen": {"velocity_gain": 0.003, "g_opt": 139.7, "rate_to_activation": 0.93},
}
"""What the calibration produced (filled in by the calibration run)."""


@dataclasses.dataclass(frozen=True)
class SpindleParams:
  """Constants of the reflex law.

  Attributes:
    gain: ``G_s`` (impulses/s per unit strain), the paper's scale; >= 0.
    velocity_gain: ``k_v`` (s^0.3).
    rate_to_activation: ``c`` (activation per impulse/s).
    saturation: upper bound of the feedback activation (0.35).
    exponent: velocity exponent (0.3).
  """

  gain: float = 150.0
  velocity_gain: float = VELOCITY_GAIN_S03
  rate_to_activation: float = RATE_TO_ACTIVATION
  saturation: float = FEEDBACK_SATURATION
  exponent: float = VELOCITY_EXPONENT

  def __post_init__(self):
    for name in ("gain", "velocity_gain", "rate_to_activation", "saturation", "exponent"):
      value = getattr(self, name)
      if not (isinstance(value, (int, float, np.floating, np.integer)) and np.isfinite(value) and value >= 0):
        raise InputError(f"{name}: expected a finite number >= 0, got {value!r}")
    if self.exponent <= 0:
      raise InputError(f"exponent: expected a positive exponent, got {self.exponent!r}")


def firing_rate(lengths_m, velocities_m_s, desired_lengths_m, desired_velocities_m_s, l0_m,
                params: SpindleParams = SpindleParams()) -> np.ndarray:
  """Spindle firing rate ``R`` (impulses/s), the reference (non-fused) form.

  Args:
    lengths_m, velocities_m_s: sensed musculotendon lengths and velocities
      ``(..., n_muscles)`` (m, m/s; positive velocity = lengthening).
    desired_lengths_m, desired_velocities_m_s: the planned values at the same
      instant, same shapes.
    l0_m: optimal lengths ``(n_muscles,)`` used for normalisation, m.
  """
  l0 = np.asarray(l0_m, dtype=float)
  strain = (np.asarray(lengths_m, float) - desired_lengths_m) / l0
  rate = (np.asarray(velocities_m_s, float) - desired_velocities_m_s) / l0
  drive = strain + params.velocity_gain * np.sign(rate) * np.abs(rate) ** params.exponent
  return params.gain * np.maximum(drive, 0.0)


def feedback_activation(lengths_m, velocities_m_s, desired_lengths_m, desired_velocities_m_s, l0_m,
                        params: SpindleParams = SpindleParams()) -> np.ndarray:
  """``min(saturation, c R)``, shape as the inputs (see :func:`firing_rate`)."""
  rate = firing_rate(lengths_m, velocities_m_s, desired_lengths_m, desired_velocities_m_s, l0_m, params)
  return np.minimum(params.saturation, params.rate_to_activation * rate)


# --------------------------------------------------------------------------
# Delays: MuJoCo native sensor history.
# --------------------------------------------------------------------------

def delay_steps(delay_s: float, timestep_s: float) -> int:
  """The delay as a whole number of physics steps.

  Raises:
    InputError: a negative or non-finite delay, or one that is not a whole
      number of steps (to 1e-6 of a step).
  """
  if not np.isfinite(delay_s) or delay_s < 0:
    raise InputError(f"delay_s: expected a delay >= 0 in s, got {delay_s!r}")
  if not np.isfinite(timestep_s) or timestep_s <= 0:
    raise InputError(f"timestep_s: expected a positive time step in s, got {timestep_s!r}")
  n = round(delay_s / timestep_s)
  if abs(n * timestep_s - delay_s) > 1e-6 * timestep_s:
    raise InputError(f"delay_s: expected a whole number of time steps of {timestep_s} s, got {delay_s!r}")
  return int(n)


def muscle_sensor_names(spec_or_model, muscle_names) -> tuple[list[str], list[str]]:
  """Names of the length and velocity sensors of the muscles, in muscle order."""
  return ([f"{n}{LENGTH_SENSOR_SUFFIX}" for n in muscle_names],
          [f"{n}{VELOCITY_SENSOR_SUFFIX}" for n in muscle_names])


def add_sensor_delay(spec: mujoco.MjSpec, delay_s: float, timestep_s: float,
                     extra_sensors: Sequence[str] = ()) -> int:
  """Give the muscle length/velocity sensors (and ``extra_sensors``) a native delay (edits ``spec``).

  Sets ``nsample = n``, zero-order hold and ``delay = (n - 1/2) dt`` on every
  ``<muscle>_length`` and ``<muscle>_velocity`` sensor and on each named extra
  sensor (see the module docstring for why the half step), and the spec's
  timestep to ``dt``.

  Returns:
    ``n``, the delay in physics steps.

  Raises:
    InputError: a delay that is not a whole number of steps, or a missing sensor.
  """
  n = delay_steps(delay_s, timestep_s)
  spec.option.timestep = timestep_s
  names = [a.name for a in spec.actuators]
  lengths, velocities = muscle_sensor_names(spec, names)
  wanted = set(lengths) | set(velocities) | set(extra_sensors)
  found = set()
  for sensor in spec.sensors:
    if sensor.name in wanted:
      found.add(sensor.name)
      sensor.nsample = n
      sensor.interp = 0  # zero-order hold
      sensor.delay = (n - 0.5) * timestep_s if n > 0 else 0.0
  missing = wanted - found
  if missing:
    raise InputError(f"model: missing sensors {', '.join(sorted(missing))}")
  return n


def build_model(delay_s: float = 0.015, timestep_s: float = 0.001, **load_kwargs) -> tuple[mujoco.MjModel, int]:
  """Compile the trunk model with delayed muscle sensors.

  Args:
    delay_s: transmission delay, s (a whole number of steps).
    timestep_s: physics step, s.
    **load_kwargs: passed to :func:`mjtrunk.model.load_spec` (e.g.
      ``activation_dynamics=True``).

  Returns:
    ``(model, n_delay_steps)``.
  """
  from mjtrunk.model import load_spec
  spec = load_spec(**load_kwargs)
  n = add_sensor_delay(spec, delay_s, timestep_s)
  return spec.compile(), n


def sensor_addresses(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """``(length_ids, velocity_ids, tendon_ids)`` of the muscles, each ``(nu,)``, in actuator order.

  The sensor ids index ``model.sensor_*``; the sensors are scalar, so
  ``sensordata[model.sensor_adr[id]]`` is the reading.
  """
  names = [model.actuator(i).name for i in range(model.nu)]
  lengths, velocities = muscle_sensor_names(model, names)
  lid = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, n) for n in lengths])
  vid = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, n) for n in velocities])
  if np.any(lid < 0) or np.any(vid < 0):
    raise InputError("model: every muscle needs <name>_length and <name>_velocity sensors")
  return lid, vid, np.array([model.actuator_trnid[i, 0] for i in range(model.nu)])


def reset_history(model: mujoco.MjModel, data: mujoco.MjData) -> None:
  """Fill the muscle sensors' delay history with the current true values.

  Call after setting the initial state (``qpos``, ``qvel``) and running at
  least the position and velocity stages (e.g. ``mj_forward``): every
  history sample gets the current tendon length / velocity, i.e. the body is
  taken to have been at rest in this state before t = 0. Sensors without
  history are left alone.
  """
  lid, vid, tid = sensor_addresses(model)
  for ids, values in ((lid, data.ten_length[tid]), (vid, data.ten_velocity[tid])):
    for sid, value in zip(ids, values):
      nsample = int(model.sensor_history[sid, 0])
      if nsample <= 0:
        continue
      adr = model.sensor_historyadr[sid]
      phase = float(data.history[adr])
      mujoco.mj_initSensorHistory(model, data, int(sid), None, np.full((nsample, 1), value), phase)


class Reflex:
  """The reflex law evaluated inside the step loop, allocation-free.

  Reads the (delayed) muscle sensors from ``data.sensordata`` and writes the
  feedback activation. The sensors of one kind must be contiguous in
  ``sensordata`` in muscle order (true of the packaged model); otherwise a
  gather is used.

  Args:
    model, data: the compiled model (with delayed sensors) and its data.
    desired_lengths_m: ``(n_steps, nu)`` planned lengths at the *delayed*
      instants ``t_k - delay`` (the comparison the delayed signal needs), m.
    desired_velocities_m_s: ``(n_steps, nu)`` the same for velocities, m/s.
    l0_m: ``(nu,)`` normalisation lengths, m.
    params: the reflex constants.
  """

  def __init__(self, model, data, desired_lengths_m, desired_velocities_m_s, l0_m,
               params: SpindleParams = SpindleParams()):
    lid, vid, _ = sensor_addresses(model)
    nu = model.nu
    ladr, vadr = model.sensor_adr[lid], model.sensor_adr[vid]
    self.params = params
    # [lengths | velocities], fused scaled desired values; W scales the errors.
    if np.array_equal(vadr, ladr + nu) and np.array_equal(ladr, ladr[0] + np.arange(nu)):
      self._sensed = data.sensordata[ladr[0]:ladr[0] + 2 * nu]
      self._gather = None
    else:
      self._sensed = np.empty(2 * nu)
      self._gather = np.concatenate([ladr, vadr])
    self._data = data
    desired = np.concatenate([np.asarray(desired_lengths_m, float), np.asarray(desired_velocities_m_s, float)], 1)
    self.desired = np.ascontiguousarray(desired)
    l0 = np.asarray(l0_m, dtype=float)
    g = params.gain * params.rate_to_activation
    # Velocity part: (s |de|)^p = s^p |de|^p, so scale inside the power by
    # (g k_v)^(1/p) and no multiply is needed after it.
    self._weight = np.concatenate([g / l0, (g * params.velocity_gain) ** (1.0 / params.exponent) / l0])
    self._err = np.empty(2 * nu)
    self._len_err = self._err[:nu]
    self._vel_err = self._err[nu:]
    self._vel_term = np.empty(nu)
    self._nu = nu
    self._exponent = params.exponent
    self._saturation = params.saturation

  def __call__(self, k: int, out: np.ndarray) -> np.ndarray:
    """Feedback activation ``(nu,)`` at step ``k`` into ``out`` (returned)."""
    sensed = self._sensed
    if self._gather is not None:
      np.take(self._data.sensordata, self._gather, out=sensed)
    err, vt = self._err, self._vel_term
    np.subtract(sensed, self.desired[k], out=err)
    np.multiply(err, self._weight, out=err)
    np.abs(self._vel_err, out=vt)
    np.power(vt, self._exponent, out=vt)
    np.copysign(vt, self._vel_err, out=vt)
    np.add(self._len_err, vt, out=out)
    np.maximum(out, 0.0, out=out)
    np.minimum(out, self._saturation, out=out)
    return out
