"""Environment stepping cost against raw ``mj_step`` (same model, same physics steps).

For each task, one control step of the dm_control environment (10 physics
steps of 1 ms plus the task's action, observation and reward work) is timed
against 10 calls' worth of ``mujoco.mj_step(model, data, 10)`` on the same
compiled model with the same activations, interleaved in the same process
(rounds alternate, best-of-rounds per side) so machine load hits both alike.

Run: ``.venv/bin/python benchmarks/bench_env.py [--steps N] [--rounds R]``.
Prints a Markdown table and writes it to ``benchmarks/results/env.md``.
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import platform
import time

import mujoco
import numpy as np

from mjtrunk import env


def _time_env(environment, actions) -> float:
  environment.reset()
  start = time.perf_counter()
  for a in actions:
    environment.step(a)
  return time.perf_counter() - start


def _time_raw(model, data, actions, n_sub) -> float:
  mujoco.mj_resetData(model, data)
  mujoco.mj_forward(model, data)
  start = time.perf_counter()
  for a in actions:
    data.ctrl[:] = a
    mujoco.mj_step(model, data, n_sub)
  return time.perf_counter() - start


def main(argv=None) -> str:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=100, help="control steps per timing (default 100)")
  parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7)")
  args = parser.parse_args(argv)

  rows = []
  for task in env.ALL_TASKS:
    for delay in (0.0, 0.015):
      # time_limit long enough that no episode ends inside a timing.
      environment = env.load(task, task_kwargs={"random": 0, "proprioceptive_delay_s": delay,
                                                "time_limit": 10.0 * args.steps})
      n_sub = environment._n_sub_steps  # pylint: disable=protected-access
      model = environment.physics.model.ptr
      data = mujoco.MjData(model)
      rng = np.random.default_rng(0)
      # Small co-contraction so that neither side falls onto the joint limit.
      actions = 0.1 + 0.05 * rng.random((args.steps, model.nu))
      env_times, raw_times = [], []
      for _ in range(args.rounds):
        env_times.append(_time_env(environment, actions))
        raw_times.append(_time_raw(model, data, actions, n_sub))
      t_env = min(env_times) / (args.steps * n_sub)
      t_raw = min(raw_times) / (args.steps * n_sub)
      rows.append((task, delay, n_sub, t_raw * 1e6, t_env * 1e6, t_env / t_raw))

  lines = [
      "| task | delay (ms) | physics steps / control step | raw mj_step (µs/step) | env.step (µs/physics step) "
      "| ratio env / raw (target ≤ 2) |",
      "|---|---|---|---|---|---|",
  ]
  for task, delay, n_sub, raw, envt, ratio in rows:
    lines.append(f"| {task} | {delay * 1e3:.0f} | {n_sub} | {raw:.2f} | {envt:.2f} | {ratio:.2f} |")
  table = "\n".join(lines)
  header = (f"# Environment stepping vs raw mj_step\n\n"
            f"{datetime.date.today().isoformat()}, {platform.platform()}, {platform.machine()}, "
            f"{platform.processor() or 'cpu'}, Python {platform.python_version()}, mujoco {mujoco.__version__}; "
            f"{args.steps} control steps × best of {args.rounds} interleaved rounds.\n\n")
  print(table)
  out = pathlib.Path(__file__).resolve().parent / "results" / "env.md"
  out.parent.mkdir(parents=True, exist_ok=True)
  tmp = out.with_suffix(".md.tmp")
  tmp.write_text(header + table + "\n")
  tmp.replace(out)
  return table


if __name__ == "__main__":
  main()
