"""Static optimization speed: DAQP fast path vs qpsolvers front vs OSQP vs SciPy SLSQP, same frames.

Frames: the paper's task (upright to 60 deg in 1 s), min-jerk, min-peak-torque
and min-energy, 101 frames each. Targets: <= 50 us/frame without and <= 300
us/frame with the stability constraint (median), >= 50x faster than SLSQP.
"Solve" times are the optimisation per frame (QP solves, eigen-decompositions
and cuts); "total" adds MuJoCo kinematics, gain/bias and matrix build.
SLSQP solves the same problems (warm-started from the previous frame, analytic
gradients; stability as the nonlinear constraint lambda_min(H(a)) >= eps with
its eigenvector gradient) on every 4th frame to keep the run short. Per frame, the minimum of 3 timings.
Run: ``.venv/bin/python benchmarks/bench_activation.py``
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.optimize

from _common import report
from mjtrunk import activation, stability, trajectory
from mjtrunk.model import TrunkModel

COSTS = ("min_jerk", "min_peak_torque", "min_energy")
SLSQP_STRIDE = 4
REPEATS = 3
"""Each frame is timed this many times and the minimum kept (shared, noisy machine)."""


def slsqp_frame(fp: activation.FrameProblem, x0, with_stability: bool, eps: float):
  terms = fp.terms
  cons = [{"type": "eq", "fun": lambda a: fp.a_eq @ a - fp.b_eq, "jac": lambda a: fp.a_eq}]
  if with_stability:
    def lam(a):
      return np.linalg.eigvalsh(terms.hessian(a))[0] - eps

    def dlam(a):
      v = np.linalg.eigh(terms.hessian(a))[1][:, 0]
      return terms.cut(v)[0]
    cons.append({"type": "ineq", "fun": lam, "jac": dlam})
  res = scipy.optimize.minimize(lambda a: a @ a, x0, jac=lambda a: 2 * a, bounds=[(0, 1)] * len(x0),
                                constraints=cons, method="SLSQP", options={"ftol": 1e-10, "maxiter": 500})
  return res.x, res.success


def run_slsqp(tm, traj, with_stability: bool, eps: float):
  times, sols, ok = [], [], 0
  x0 = np.zeros(tm.n_muscles)
  frames = range(0, traj.n_frames, SLSQP_STRIDE)
  for k in frames:
    fp = activation.frame_problem(tm, traj.qpos[k], traj.qvel[k], traj.torques_nm[k])
    best = float("inf")
    for _ in range(REPEATS):
      t0 = time.perf_counter()
      x, success = slsqp_frame(fp, x0, with_stability, eps)
      best = min(best, time.perf_counter() - t0)
    times.append(best)
    ok += bool(success)
    sols.append(x)
    x0 = x
  return np.array(times), np.array(sols), list(frames), ok


def main() -> None:
  warnings.simplefilter("ignore")
  tm = TrunkModel()
  eps = stability.DEFAULT_EPSILON_NM_RAD
  trajs = [trajectory.optimize(c, dt_s=0.01, model=tm.model) for c in COSTS]
  rows = []
  med = {}
  for label, kwargs in [
      ("DAQP direct (fast path)", dict()),
      ("DAQP via qpsolvers", dict(fast_path=False)),
      ("OSQP via qpsolvers", dict(solver="osqp")),
      ("DAQP direct + stability", dict(stability_constraint=True)),
      ("DAQP via qpsolvers + stability", dict(stability_constraint=True, fast_path=False)),
      ("DAQP direct + stability, seeded cuts", dict(stability_constraint=True, seed_cuts=True)),
  ]:
    solve, total, cuts, infeasible, same = [], [], [], 0, []
    for traj in trajs:
      activation.static_optimization(tm, traj, **kwargs)  # warm up
      runs = [activation.static_optimization(tm, traj, **kwargs) for _ in range(REPEATS)]
      r = runs[0]
      best = np.min([x.solve_time_s for x in runs], axis=0)
      solve.append(best)
      same.append(best[::SLSQP_STRIDE])
      total.append(np.min([x.solve_time_s + x.setup_time_s for x in runs], axis=0))
      cuts.append(r.n_cuts)
      infeasible += len(r.infeasible)
    solve, total, cuts = np.concatenate(solve), np.concatenate(total), np.concatenate(cuts)
    med[label] = np.median(np.concatenate(same))  # on the frames SLSQP solves
    rows.append([label, np.median(solve) * 1e6, np.percentile(solve, 90) * 1e6, np.median(total) * 1e6,
                 float(cuts.mean()), infeasible])
  # SLSQP on the same frames, and its agreement with the QP.
  slsqp_med, agree = {}, {}
  for with_stab in (False, True):
    times, dev, ok_count, n_frames = [], [], 0, 0
    for traj in trajs:
      ref = activation.static_optimization(tm, traj, stability_constraint=with_stab)
      t, sols, frames, ok = run_slsqp(tm, traj, with_stab, eps)
      times.append(t)
      ok_count += ok
      n_frames += len(frames)
      feas = ref.feasible[frames]
      dev.append(np.abs(sols[feas] - ref.activations[frames][feas]).max(initial=0.0))
    times = np.concatenate(times)
    label = "SciPy SLSQP" + (" + stability" if with_stab else "")
    slsqp_med[with_stab] = np.median(times)
    agree[with_stab] = (max(dev), ok_count, n_frames)
    rows.append([label, np.median(times) * 1e6, np.percentile(times, 90) * 1e6, float("nan"), float("nan"), 0])
  table = []
  for row in rows:
    label = row[0]
    with_stab = "stability" in label
    ratio = slsqp_med[with_stab] / med.get(label, row[1] * 1e-6)
    table.append(row[:5] + [ratio])
  notes = (f"{len(trajs)} costs x {trajs[0].n_frames} frames (SLSQP: every {SLSQP_STRIDE}th frame). Targets: "
           f"<= 50 us without / <= 300 us with stability (median solve), >= 50x SLSQP. "
           f"Ratio: SLSQP median / method median on the same (every 4th) frames. "
           f"SLSQP max |a - a_QP| on feasible frames: {agree[False][0]:.2g} without, {agree[True][0]:.2g} with "
           f"stability; SLSQP success {agree[False][1]}/{agree[False][2]} and {agree[True][1]}/{agree[True][2]}. "
           f"Stability runs: q = 4, first-order stiffness (Cardan coordinates), eps = {eps} N m/rad. "
           f"'total' adds MuJoCo kinematics, gain/bias (two mj_fwdActuation calls) and the Hessian terms.")
  report("activation", "Static optimization per frame (trunk18, 3 costs, 60 deg in 1 s)",
         ["method", "median solve us", "p90 solve us", "median total us", "mean cuts", "ratio SLSQP/method"],
         [[r[0], r[1], r[2], r[3], r[4], r[5]] for r in table], notes=notes)


if __name__ == "__main__":
  main()
