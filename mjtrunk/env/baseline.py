"""Baseline policy for the trunk tasks: planned feed-forward plus spindle reflex.

The policy is the paper's controller packaged as a dm_env policy
(``action = policy(time_step)``):

* Feed-forward: the planned movement's static-optimization activations
  (:func:`mjtrunk.simulate.feedforward_activations`, i.e.
  :func:`mjtrunk.activation.static_optimization` of the planned
  ``mj_inverse`` torques). The plan is the task's own (``track``), the
  minimum-jerk movement to the target in ``movement_s`` then a hold
  (``flex``), or holding upright (``stabilize``).
* Feedback: the spindle reflex of :func:`mjtrunk.spindle.feedback_activation`
  (the calibrated constants of :mod:`mjtrunk.spindle`, gain ``G_s``), from the
  *observed* muscle lengths and velocities -- which carry the task's
  ``proprioceptive_delay_s`` -- against the planned ones at the delayed
  instant ``t - delay``.
* Action: ``clip(ff + fb, 0, 1)``.

Decisions (the issue is silent):

* The policy acts once per control step (10 ms by default) and the action is
  held over it: feed-forward is the plan value at the middle of the step, the
  reflex uses the observation at the step's start. (:mod:`mjtrunk.simulate`
  evaluates the reflex every 1 ms physics step instead; with
  ``environment_kwargs={"n_sub_steps": 1}`` the policy does the same.)
* ``stabilize`` holds upright, where the planned torque is zero and static
  optimization without the stability constraint returns zero activation (an
  unstable equilibrium: gravity gives -m g h = -120 N m/rad). The baseline
  therefore uses the stability-constrained feed-forward
  (``stability_constraint=True``, the activation module's default margin)
  for ``stabilize``, and the paper's unconstrained one for ``track`` and
  ``flex`` (its Cases 4-5: minimum jerk, no stability constraint, reflex).
* The time of the step is read from ``environment.physics.time()`` (the
  policy's clock); everything else comes from the observation.
"""

from __future__ import annotations

import numpy as np

from mjtrunk import simulate
from mjtrunk import spindle
from mjtrunk import trajectory
from mjtrunk.env import trunk
from mjtrunk.errors import InputError
from mjtrunk.model import TrunkModel


def random_policy(action_spec, seed=None):
  """Uniform random activations within ``action_spec`` (a new draw every step)."""
  rng = np.random.RandomState(seed)
  return lambda time_step: rng.uniform(action_spec.minimum, action_spec.maximum)


class BaselinePolicy:
  """Feed-forward plus spindle reflex for one environment of :mod:`mjtrunk.env`.

  Args:
    environment: an environment returned by :func:`mjtrunk.env.load`.
    gain: spindle gain ``G_s`` (the paper's scale; 0 disables the reflex).
    stability_constraint: feed-forward with the stability constraint; default
      True for ``stabilize``, False otherwise (see the module's Decisions).
    movement_s: duration of the planned movement for ``flex``, s.
    params: full :class:`mjtrunk.spindle.SpindleParams` (overrides ``gain``).

  Call it with a ``dm_env.TimeStep``; it returns the ``(18,)`` action.
  """

  def __init__(self, environment, gain: float = 150.0, stability_constraint: bool | None = None,
               movement_s: float = 1.0, params: spindle.SpindleParams | None = None):
    self.environment = environment
    physics, task = environment.physics, environment.task
    model = physics.model.ptr
    self.params = params if params is not None else spindle.SpindleParams(gain=float(gain))
    if isinstance(task, trunk.Track):
      plan = task.ensure_plan(physics).trajectory
      constrained = False
    elif isinstance(task, trunk.Flex):
      plan = trajectory.optimize("min_jerk", start=np.zeros(3), target=task._target,  # pylint: disable=protected-access
                                 duration_s=movement_s, model=model)
      constrained = False
    elif isinstance(task, trunk.Stabilize):
      plan = trajectory.optimize("min_jerk", start=np.zeros(3), target=np.zeros(3), duration_s=0.01, model=model)
      constrained = True
    else:
      raise InputError(f"environment: expected a task of mjtrunk.env, got {type(task).__name__}")
    if stability_constraint is not None:
      constrained = bool(stability_constraint)
    self.plan = plan
    self.stability_constraint = constrained
    self.feedforward = simulate.feedforward_activations(plan, model, stability_constraint=constrained)
    # Planned muscle lengths and velocities on the plan's frames.
    kinematics = TrunkModel(model)
    self.desired_lengths = np.array([kinematics.lengths(q) for q in plan.qpos])
    self.desired_velocities = np.array([kinematics.velocities(q, w) for q, w in zip(plan.qpos, plan.qvel)])
    self.l0 = kinematics.l0_m
    self.delay_s = physics.proprioceptive_delay_s()
    self._times = np.asarray(plan.times_s, dtype=float)
    self._half_step = 0.5 * environment.control_timestep()

  def _interp(self, values, t):
    times = self._times
    if t <= times[0]:
      return values[0]
    if t >= times[-1]:
      return values[-1]
    k = int(np.searchsorted(times, t, side="right")) - 1
    w = (t - times[k]) / (times[k + 1] - times[k])
    return (1 - w) * values[k] + w * values[k + 1]

  def feedforward_at(self, time_s: float) -> np.ndarray:
    """Planned feed-forward activations at ``time_s`` (held after the plan), (18,)."""
    return self._interp(self.feedforward, time_s)

  def feedback(self, observation, time_s: float) -> np.ndarray:
    """Spindle feedback activations ``(18,)`` from an observation taken at ``time_s``."""
    t = time_s - self.delay_s
    # After the movement the plan rests at its final posture (zero velocity).
    desired_v = self._interp(self.desired_velocities, t) if t < self._times[-1] else np.zeros_like(self.l0)
    return spindle.feedback_activation(observation["muscle_lengths"], observation["muscle_velocities"],
                                       self._interp(self.desired_lengths, t), desired_v, self.l0, self.params)

  def __call__(self, time_step) -> np.ndarray:
    t = self.environment.physics.time()
    action = self.feedforward_at(t + self._half_step)
    if self.params.gain > 0:
      action = action + self.feedback(time_step.observation, t)
    return np.clip(action, 0.0, 1.0)


def episode_return(environment, policy) -> float:
  """Undiscounted return of one episode of ``environment`` under ``policy``."""
  time_step = environment.reset()
  total = 0.0
  while not time_step.last():
    time_step = environment.step(policy(time_step))
    total += time_step.reward
  return total
