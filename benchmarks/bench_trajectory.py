"""Benchmark: the three optimal-trajectory solves of the paper's task (0 -> 60 deg flexion in 1 s, N = 7, 1 ms grid).

Each dedicated solver of :mod:`mjtrunk.trajectory` (exact linear least squares for min-jerk; SLSQP on the
epigraph with exact Jacobians for min-peak-torque; Levenberg-Marquardt on sqrt(dt) tau residuals for
min-energy) is timed against a plain ``scipy.optimize.minimize`` (its default BFGS with finite-difference
gradients) on the raw formulation - ``max_t ||tau||``, ``int tau^2 dt``, ``int jerk^2 dt`` - using the same
vectorized rigid-body torques, in the same run. Each time is the best of ``REPEATS`` runs (shared machine).
The total ``optimize()`` time (setup, solve, final mj_inverse pass) is reported too.

Run: ``.venv/bin/python benchmarks/bench_trajectory.py``; writes ``benchmarks/results/trajectory.md``.
"""

from __future__ import annotations

import datetime
import math
import platform
import time

import numpy as np
from scipy import optimize as sopt

from mjtrunk import trajectory as tr
from mjtrunk.model import load_model
from _common import save

REPEATS = 3
COSTS = ("min_jerk", "min_peak_torque", "min_energy")


def _best_time(fn, repeats=REPEATS):
  best, result = float("inf"), None
  for _ in range(repeats):
    t0 = time.perf_counter()
    result = fn()
    best = min(best, time.perf_counter() - t0)
  return best, result


def _raw_objective(problem, cost):
  if cost == "min_peak_torque":
    return lambda c: float(np.max(np.linalg.norm(problem.torques(c), axis=1)))
  if cost == "min_energy":
    return lambda c: float(problem.weights @ np.sum(problem.torques(c) ** 2, axis=1))
  return lambda c: float(problem.weights @ np.sum(problem.kinematics(c)[3] ** 2, axis=1))


def main() -> str:
  model = load_model()
  rows = []
  for cost in COSTS:
    _, problem = tr._setup((0, 0, 0), (math.pi / 3, 0, 0), 1.0, 7, 0.001, model)
    x0 = np.zeros(3 * problem.n_basis)
    solver = tr._SOLVERS[cost][1]
    t_ours, (c_ours, _) = _best_time(lambda: solver(problem, x0))
    t_total, traj = _best_time(lambda: tr.optimize(cost, model=model))
    objective = _raw_objective(problem, cost)
    t_plain, res = _best_time(lambda: sopt.minimize(objective, x0), repeats=1)
    rows.append((cost, t_ours, t_total, t_plain, t_plain / t_ours, objective(c_ours), res.fun, res.nfev,
                 traj.cost_value))
  header = ("| cost | mjtrunk solve (s) | optimize() total (s) | plain minimize (s) | speed-up | "
            "cost mjtrunk | cost plain | plain nfev |")
  lines = [header, "|" + "---|" * 8]
  for cost, t_ours, t_total, t_plain, ratio, f_ours, f_plain, nfev, _ in rows:
    lines.append(f"| {cost} | {t_ours:.4f} | {t_total:.4f} | {t_plain:.3f} | {ratio:.0f}x | {f_ours:.6g} | "
                 f"{f_plain:.6g} | {nfev} |")
  table = "\n".join(lines)
  stamp = (f"{datetime.date.today().isoformat()}, {platform.machine()}, {platform.processor() or 'cpu'}, "
           f"Python {platform.python_version()}, {platform.system()} {platform.release()}")
  text = (f"# Trajectory optimization benchmark\n\n{stamp}\n\nPaper's task (0 -> 60 deg flexion, T = 1 s, N = 7, "
          f"1 ms grid). Speed-up = plain scipy.optimize.minimize (BFGS, finite differences, raw max / integral) "
          f"time / mjtrunk dedicated-solver time, same run, same vectorized torques; best of {REPEATS} for "
          f"mjtrunk, one run for the plain baseline. Costs: min_jerk rad^2/s^5, min_peak_torque N m, "
          f"min_energy N^2 m^2 s (lower is better).\n\n{table}\n")
  save("trajectory", text)
  return text


if __name__ == "__main__":
  main()
