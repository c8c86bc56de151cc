"""Engine limit: raw ``mj_step`` in a Python loop vs ``mujoco.rollout`` for the trunk model.

Every later speed target is a ratio to these numbers, measured in the same run.
Run: ``.venv/bin/python benchmarks/bench_engine.py``
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

from _common import best_of, report
from mjtrunk.model import load_model

N_STEPS = 1000  # 1 s at the model's 1 ms step


def main() -> None:
  model = load_model()
  data = mujoco.MjData(model)
  rng = np.random.default_rng(0)
  controls = rng.uniform(0.0, 0.3, size=(N_STEPS, model.nu))
  state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
  state0 = np.zeros(mujoco.mj_stateSize(model, state_spec))
  mujoco.mj_resetData(model, data)
  mujoco.mj_getState(model, data, state0, state_spec)

  def python_loop():
    mujoco.mj_resetData(model, data)
    for k in range(N_STEPS):
      data.ctrl[:] = controls[k]
      mujoco.mj_step(model, data)

  def engine_rollout():
    rollout.rollout(model, data, state0[None], controls[None])

  def batched_rollout():
    rollout.rollout(model, data, np.repeat(state0[None], 16, 0), controls[None])

  engine_rollout()  # warm up
  t_loop = best_of(python_loop, 7)
  t_roll = best_of(engine_rollout, 7)
  t_batch = best_of(batched_rollout, 3) / 16
  rows = [
      ["mujoco.rollout, 1 x 1 s", t_roll * 1e3, t_roll / N_STEPS * 1e6, 1.0 / t_roll, 1.0],
      ["mujoco.rollout, 16 x 1 s (per rollout)", t_batch * 1e3, t_batch / N_STEPS * 1e6, 1.0 / t_batch,
       t_batch / t_roll],
      ["Python loop of mj_step, 1 s", t_loop * 1e3, t_loop / N_STEPS * 1e6, 1.0 / t_loop, t_loop / t_roll],
  ]
  report("engine", "Engine limit: trunk18, 1000 steps of 1 ms, random activations",
         ["run", "wall ms", "us / step", "real-time factor", "ratio to rollout"], rows,
         notes="Best of 7 (3 for the batch). The rollout row is the reference for later closed-loop targets.")


if __name__ == "__main__":
  main()
