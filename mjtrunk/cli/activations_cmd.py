"""``mjtrunk activations``: static optimization of muscle activations along a planned movement.

Prints the paper's Table 5 quantities (per-muscle mean/peak activation and
force, mean/peak L5/S1 compression and anterior shear, mean lateral shear),
the smallest stability eigenvalue, the number of frames where the stability
constraint was active, the infeasible frames and the median solve time.
"""

from __future__ import annotations

import math

import numpy as np

from mjtrunk.cli import common
from mjtrunk.errors import InputError


def closed_form_min_jerk(model, target=(math.pi / 3, 0.0, 0.0), duration_s: float = 1.0, n_frames: int = 101):
  """The min-jerk quintic ``theta(t) = theta_f (10 tau^3 - 15 tau^4 + 6 tau^5)`` as a Trajectory.

  Used until/unless :func:`mjtrunk.trajectory.optimize` is available (the
  min-jerk optimum *is* this quintic, coefficients zero).

  Args:
    model: ``mujoco.MjModel``.
    target: ``(3,)`` final Cardan angles, rad (start upright).
    duration_s: movement time, s.
    n_frames: number of samples including both ends.
  """
  from mjtrunk.inverse import net_joint_torques
  from mjtrunk.model import cardan_to_ball
  from mjtrunk.trajectory import Trajectory
  if not duration_s > 0:
    raise InputError(f"duration: must be > 0 s, got {duration_s}")
  if int(n_frames) < 2:
    raise InputError(f"n_frames: must be >= 2, got {n_frames}")
  t = np.linspace(0.0, duration_s, int(n_frames))
  tau = t / duration_s
  s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
  ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration_s
  dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration_s**2
  theta_f = np.asarray(target, dtype=float)
  ang, rat, acc = s[:, None] * theta_f, ds[:, None] * theta_f, dds[:, None] * theta_f
  qpos, qvel, qacc = cardan_to_ball(ang, rat, acc)
  torques = net_joint_torques(model, qpos, qvel, qacc)
  return Trajectory(t, ang, rat, acc, qpos, qvel, qacc, torques, cost="min_jerk",
                    diagnostics={"solver": "closed form"})


def planned_trajectory(model, cost: str, target=(math.pi / 3, 0.0, 0.0), duration_s: float = 1.0,
                       dt_s: float = 0.01):
  """The optimal trajectory for ``cost`` from :func:`mjtrunk.trajectory.optimize` when it exists,
  else (``min_jerk`` only) the closed-form quintic."""
  from mjtrunk import trajectory
  optimize = getattr(trajectory, "optimize", None)
  if optimize is not None:
    return optimize(cost, start=(0.0, 0.0, 0.0), target=target, duration_s=duration_s, dt_s=dt_s, model=model)
  if cost != "min_jerk":
    raise InputError(f"cost: only 'min_jerk' is available until the trajectory optimizer lands, got {cost!r}")
  return closed_form_min_jerk(model, target, duration_s, int(round(duration_s / dt_s)) + 1)


def add_task_arguments(p) -> None:
  """``--cost``, ``--target-deg``, ``--duration``, ``--dt``, ``--model`` (shared with ``stiffness``)."""
  p.add_argument("--cost", required=True, help="trajectory cost (min_jerk, min_peak_torque, min_energy, ...)")
  p.add_argument("--target-deg", type=float, nargs=3, default=(60.0, 0.0, 0.0),
                 metavar=("FLEX", "LAT", "TWIST"), help="final posture, degrees (default 60 0 0)")
  p.add_argument("--duration", type=float, default=1.0, help="movement time, s (default 1)")
  p.add_argument("--dt", type=float, default=0.01, help="time step of the frames, s (default 0.01)")
  p.add_argument("--model", help="MJCF file (default: the packaged trunk18.xml)")


def register(subparsers) -> None:
  p = subparsers.add_parser("activations", help="static optimization of muscle activations (Table 5)")
  add_task_arguments(p)
  p.add_argument("--stability", action="store_true", help="impose the spinal-stability constraint")
  p.add_argument("--q", type=float, default=4.0, help="Bergmark stiffness coefficient (default 4)")
  p.add_argument("--epsilon", type=float, default=None, help="stability margin, N m/rad (default 1)")
  p.add_argument("--solver", default="daqp", help="QP solver (qpsolvers name; default daqp)")
  p.add_argument("--full-hessian", action="store_true", help="include the T d2l/dq2 stiffness term")
  p.add_argument("--reserve", action="store_true", help="add penalised reserve torques so infeasible runs continue")
  p.add_argument("--json", action="store_true", help="print JSON")
  p.add_argument("--csv", metavar="FILE", help="write per-frame activations, forces and L5/S1 loads")
  p.set_defaults(func=run)


def compute(args):
  """Trajectory, activation result, joint reaction and summary for parsed arguments."""
  from mjtrunk import activation, inverse, stability
  from mjtrunk.model import TrunkModel, load_model
  if not (math.isfinite(args.dt) and args.dt > 0):
    raise InputError(f"--dt: must be > 0 s, got {args.dt}")
  tm = TrunkModel(load_model(args.model))
  traj = planned_trajectory(tm.model, args.cost, np.radians(args.target_deg), args.duration, args.dt)
  eps = stability.DEFAULT_EPSILON_NM_RAD if args.epsilon is None else args.epsilon
  result = activation.static_optimization(
      tm, traj, stability_constraint=args.stability, q=args.q, epsilon_nm_rad=eps, solver=args.solver,
      stiffness_model="full" if args.full_hessian else "first_order", reserve_torques=args.reserve)
  reaction = inverse.joint_reaction(tm, traj, result.tensions_n)
  return tm, traj, result, reaction, activation.summarize(result, reaction)


def run(args) -> int:
  tm, traj, result, reaction, summary = compute(args)
  if args.csv:
    _write_csv(args.csv, result, reaction)
  if args.json:
    common.print_json(summary)
    return 0
  s = result.settings
  print(f"cost {args.cost}, stability {'on' if s['stability'] else 'off'}, q = {s['q']:g}, solver {s['solver']}, "
        f"{result.n_frames} frames")
  print(f"{'muscle':<7} {'mean act':>9} {'peak act':>9} {'mean N':>9} {'peak N':>9}")
  for name, m in summary["muscles"].items():
    print(f"{name:<7} {m['mean_activation']:9.4f} {m['peak_activation']:9.4f} {m['mean_force_n']:9.1f} "
          f"{m['peak_force_n']:9.1f}")
  common.print_table({k: v for k, v in summary.items() if k not in ("muscles", "infeasible_frames")})
  if result.infeasible:
    first = result.infeasible[0]
    print(f"INFEASIBLE: {len(result.infeasible)} frames, first at t = {first.time_s:.4f} s "
          f"({first.kind}, deficit {first.deficit:.4g})" + (" [reserve actuators used]" if s["reserve_torques"] else ""))
  return 0


def _write_csv(path, result, reaction) -> None:
  from mjtrunk import _io
  cols = ["time_s"] + [f"{n}_activation" for n in result.muscle_names] + [f"{n}_force_n" for n in result.muscle_names]
  cols += ["compression_n", "anterior_shear_n", "lateral_shear_n", "lambda_min_nm_rad", "n_cuts", "feasible"]
  data = np.column_stack([result.times_s, result.activations, result.tensions_n, reaction.compression_n,
                          reaction.anterior_shear_n, reaction.lateral_shear_n, result.lambda_min_nm_rad,
                          result.n_cuts, result.feasible.astype(int)])
  _io.write_csv_atomic(path, cols, [[float(v) for v in row] for row in data])
