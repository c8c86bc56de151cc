"""Environment stepping cost against raw ``mj_step`` (same model, same physics steps).

For each task (with and without a 15 ms proprioceptive delay), one control
step of the dm_control environment -- ``environment.step(action)``: 10
physics steps of 1 ms plus the task's action, observation and reward work --
is timed against ``mujoco.mj_step(model, data, 10)`` on a second ``MjData``
of the same compiled model with the same action. The two are interleaved
step by step in one process (each control step is timed on both sides back
to back), so the load of this shared machine hits both alike; the table
reports the medians over all paired steps and the ratio of medians. Interleaving step by step shares the CPU caches between the two
sides (the raw side then runs ~15% slower than alone), so the table also
reports a block measurement: 300 control steps per side in alternating
blocks, best of 5 rounds.

Run: ``.venv/bin/python benchmarks/bench_env.py [--steps N]``.
Prints a Markdown table and writes it to ``benchmarks/results/env.md``.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import time

import mujoco
import numpy as np

from mjtrunk import env
from _common import save


def _paired_times(environment, model, data, actions, n_sub):
  """Per-control-step wall times (s) of env.step and of raw mj_step, interleaved."""
  environment.reset()
  mujoco.mj_resetData(model, data)
  mujoco.mj_forward(model, data)
  t_env = np.empty(len(actions))
  t_raw = np.empty(len(actions))
  clock = time.perf_counter
  for k, a in enumerate(actions):
    t0 = clock()
    environment.step(a)
    t1 = clock()
    data.ctrl[:] = a
    mujoco.mj_step(model, data, n_sub)
    t2 = clock()
    t_env[k], t_raw[k] = t1 - t0, t2 - t1
  return t_env, t_raw


def _block_times(environment, model, data, actions, n_sub, rounds=5):
  """Best-of-rounds time per control step (s) of env.step and raw mj_step, in alternating blocks."""
  best_env = best_raw = np.inf
  clock = time.perf_counter
  for _ in range(rounds):
    environment.reset()
    t0 = clock()
    for a in actions:
      environment.step(a)
    best_env = min(best_env, (clock() - t0) / len(actions))
    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)
    t0 = clock()
    for a in actions:
      data.ctrl[:] = a
      mujoco.mj_step(model, data, n_sub)
    best_raw = min(best_raw, (clock() - t0) / len(actions))
  return best_env, best_raw


def main(argv=None) -> str:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=3000, help="paired control steps per row (default 3000)")
  args = parser.parse_args(argv)

  rows = []
  for task in env.ALL_TASKS:
    for delay in (0.0, 0.015):
      # time_limit long enough that no episode ends inside a timing.
      environment = env.load(task, task_kwargs={"random": 0, "proprioceptive_delay_s": delay,
                                                "time_limit": 0.02 * args.steps + 1.0})
      n_sub = environment._n_sub_steps  # pylint: disable=protected-access
      model = environment.physics.model.ptr
      data = mujoco.MjData(model)
      rng = np.random.default_rng(0)
      # Small co-contraction so that neither side falls onto the joint limit.
      actions = 0.1 + 0.05 * rng.random((args.steps, model.nu))
      _paired_times(environment, model, data, actions[:50], n_sub)  # warm-up (plan, caches)
      t_env, t_raw = _paired_times(environment, model, data, actions, n_sub)
      env_us = np.median(t_env) / n_sub * 1e6
      raw_us = np.median(t_raw) / n_sub * 1e6
      b_env, b_raw = _block_times(environment, model, data, actions[:300], n_sub)
      rows.append((task, delay, n_sub, raw_us, env_us, env_us / raw_us, b_raw / n_sub * 1e6, b_env / n_sub * 1e6,
                   b_env / b_raw))

  lines = [
      "| task | delay (ms) | physics steps / control step | paired: raw mj_step (µs/step) | paired: env.step "
      "(µs/physics step) | paired ratio | blocks: raw (µs/step) | blocks: env (µs/physics step) | blocks ratio |",
      "|---|---|---|---|---|---|---|---|---|",
  ]
  for task, delay, n_sub, raw, envt, ratio, braw, benv, bratio in rows:
    lines.append(f"| {task} | {delay * 1e3:.0f} | {n_sub} | {raw:.2f} | {envt:.2f} | {ratio:.2f} | {braw:.2f} | "
                 f"{benv:.2f} | {bratio:.2f} |")
  table = "\n".join(lines)
  header = (f"# Environment stepping vs raw mj_step\n\n"
            f"{datetime.date.today().isoformat()}, {platform.platform()}, {platform.machine()}, "
            f"{platform.processor() or 'cpu'}, Python {platform.python_version()}, mujoco {mujoco.__version__}; "
            f"paired: {args.steps} control steps timed back to back on both sides, medians; blocks: 300 control steps "
            f"per side in alternating blocks, best of 5. Target: ratio ≤ 2.\n\n")
  save("env", header + table + "\n")
  return table


if __name__ == "__main__":
  main()
