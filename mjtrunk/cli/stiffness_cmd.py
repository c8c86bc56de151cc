"""``mjtrunk stiffness``: achieved vs minimum-required joint stiffness over time per q (Case 3 / Figure 5).

For each q, static optimization runs without and with the stability
constraint; for each run the flexion-axis muscle stiffness ``sum k_i r_iy^2``
(``k_i = q T_i / l_i``) is reported next to the minimum required
``-H_g,yy + eps`` and the smallest eigenvalue of the total Hessian.
"""

from __future__ import annotations

import math

import numpy as np

from mjtrunk.cli import common
from mjtrunk.cli.activations_cmd import add_task_arguments, planned_trajectory
from mjtrunk.errors import InputError


def register(subparsers) -> None:
  p = subparsers.add_parser("stiffness", help="achieved vs required joint stiffness over time per q (Case 3)")
  add_task_arguments(p)
  p.add_argument("--q", type=float, nargs="+", required=True, help="Bergmark coefficients, e.g. 4 10 20 40")
  p.add_argument("--solver", default="daqp", help="QP solver (qpsolvers name; default daqp)")
  p.add_argument("--full-hessian", action="store_true", help="include the T d2l/dq2 stiffness term")
  p.add_argument("--json", action="store_true", help="print JSON")
  p.set_defaults(func=run)


def compute(args) -> dict:
  from mjtrunk import activation
  from mjtrunk.model import TrunkModel, load_model
  if not (math.isfinite(args.dt) and args.dt > 0):
    raise InputError(f"--dt: must be > 0 s, got {args.dt}")
  for q in args.q:
    if not (math.isfinite(q) and q > 0):
      raise InputError(f"--q: Bergmark coefficients must be positive, got {q}")
  tm = TrunkModel(load_model(args.model))
  traj = planned_trajectory(tm.model, args.cost, np.radians(args.target_deg), args.duration, args.dt)
  model_name = "full" if args.full_hessian else "first_order"
  runs = []
  for q in args.q:
    for constrained in (False, True):
      r = activation.static_optimization(tm, traj, stability_constraint=constrained, q=q, solver=args.solver,
                                         stiffness_model=model_name)
      runs.append({
          "q": q, "stability": constrained,
          "achieved_flexion_stiffness_nm_rad": r.stiffness_flexion_nm_rad,
          "lambda_min_nm_rad": r.lambda_min_nm_rad,
          "frames_below_required": int((r.stiffness_flexion_nm_rad < r.required_stiffness_flexion_nm_rad).sum()),
          "frames_unstable": int((r.lambda_min_nm_rad < r.settings["epsilon_nm_rad"]).sum()),
          "infeasible_frames": [f.as_dict() for f in r.infeasible],
      })
  return {"cost": args.cost, "stiffness_model": model_name, "times_s": traj.times_s,
          "required_flexion_stiffness_nm_rad": r.required_stiffness_flexion_nm_rad,
          "epsilon_nm_rad": r.settings["epsilon_nm_rad"], "runs": runs}


def run(args) -> int:
  out = compute(args)
  if args.json:
    common.print_json(out)
    return 0
  req = out["required_flexion_stiffness_nm_rad"]
  print(f"cost {out['cost']}, {len(out['times_s'])} frames, stiffness model {out['stiffness_model']}; "
        f"required flexion stiffness {req.min():.1f}..{req.max():.1f} N m/rad")
  print(f"{'q':>6} {'stability':>9} {'min achieved':>13} {'frames < req':>12} {'min lambda':>11} {'unstable':>9} "
        f"{'infeasible':>10}")
  for run_ in out["runs"]:
    print(f"{run_['q']:6g} {('on' if run_['stability'] else 'off'):>9} "
          f"{run_['achieved_flexion_stiffness_nm_rad'].min():13.1f} {run_['frames_below_required']:12d} "
          f"{run_['lambda_min_nm_rad'].min():11.2f} {run_['frames_unstable']:9d} {len(run_['infeasible_frames']):10d}")
  return 0
