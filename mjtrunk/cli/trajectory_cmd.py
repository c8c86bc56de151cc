"""``mjtrunk trajectory``: an optimal point-to-point trunk movement and its summary.

Defaults are the paper's task: upright to 60 deg flexion in 1 s, N = 7, 1 ms grid.
Angles are given in degrees here (flexion, lateral bending, twist; one value
means pure flexion) and converted to radians for the library.
"""

from __future__ import annotations

import math

from mjtrunk.cli import common
from mjtrunk.errors import InputError

CSV_COLUMNS = (
    "time_s",
    "flexion_rad", "lateral_bending_rad", "twist_rad",
    "flexion_rate_rad_s", "lateral_bending_rate_rad_s", "twist_rate_rad_s",
    "flexion_acceleration_rad_s2", "lateral_bending_acceleration_rad_s2", "twist_acceleration_rad_s2",
    "omega_x_rad_s", "omega_y_rad_s", "omega_z_rad_s",
    "omega_dot_x_rad_s2", "omega_dot_y_rad_s2", "omega_dot_z_rad_s2",
    "torque_x_nm", "torque_y_nm", "torque_z_nm",
)
"""CSV columns: Cardan angles and derivatives; trunk-frame angular velocity,
acceleration and net muscular torque (ball-joint axes)."""


def register(subparsers) -> None:
  p = subparsers.add_parser("trajectory", help="optimal point-to-point trajectory and its net joint torque")
  p.add_argument("--cost", default="min_jerk",
                 help="registered cost: min_jerk, min_peak_torque, min_energy (default min_jerk)")
  p.add_argument("--target-deg", nargs="+", type=float, default=[60.0], metavar="DEG",
                 help="target posture FLEX [LAT TWIST] in degrees (default 60 0 0)")
  p.add_argument("--start-deg", nargs="+", type=float, default=[0.0], metavar="DEG",
                 help="start posture FLEX [LAT TWIST] in degrees (default 0 0 0)")
  p.add_argument("--duration", type=float, default=1.0, metavar="S", help="movement time, s (default 1)")
  p.add_argument("--n-basis", type=int, default=7, metavar="N", help="basis coefficients per DoF (default 7)")
  p.add_argument("--dt", type=float, default=0.001, metavar="S", help="time-grid step, s (default 0.001)")
  p.add_argument("--model", help="MJCF file (default: the packaged trunk18.xml)")
  p.add_argument("--json", action="store_true", help="print the summary as JSON")
  p.add_argument("--csv", metavar="FILE", help="write the sampled trajectory to FILE (atomically)")
  p.set_defaults(func=run)


def _posture_deg(values, field: str) -> tuple[float, float, float]:
  if len(values) == 1:
    values = [values[0], 0.0, 0.0]
  if len(values) != 3:
    raise InputError(f"{field}: expected FLEX or FLEX LAT TWIST in degrees, got {len(values)} values")
  if not all(math.isfinite(v) for v in values):
    raise InputError(f"{field}: angles must be finite numbers (degrees)")
  return tuple(math.radians(v) for v in values)


def run(args) -> int:
  from mjtrunk import trajectory
  from mjtrunk.model import load_model
  trajectory.get_cost(args.cost)
  target = _posture_deg(args.target_deg, "--target-deg")
  start = _posture_deg(args.start_deg, "--start-deg")
  model = load_model(args.model)
  traj = trajectory.optimize(cost=args.cost, start=start, target=target, duration_s=args.duration,
                             n_basis=args.n_basis, dt_s=args.dt, model=model)
  summary = {"cost": traj.cost, **trajectory.summarize(traj), "cost_value": traj.cost_value,
             "solve_time_s": traj.diagnostics.get("solve_time_s")}
  if args.csv:
    from mjtrunk import _io
    import numpy as np
    table = np.column_stack([traj.times_s, traj.angles_rad, traj.rates_rad_s, traj.accelerations_rad_s2,
                             traj.qvel, traj.qacc, traj.torques_nm])
    _io.write_csv_atomic(args.csv, CSV_COLUMNS, (list(map(float, row)) for row in table))
  if args.json:
    common.print_json(summary)
  else:
    common.print_table(summary)
    if not traj.diagnostics.get("success", True):
      print(f"warning: solver did not report convergence: {traj.diagnostics.get('message')}")
  return 0
