"""The paper's tables as tidy rows, CSV and Markdown.

* Table 4: kinematics and kinetics per cost (from ``mjtrunk trajectory`` metrics).
* Table 5: per right-side muscle mean and peak activation, and mean/peak L5/S1
  compression and anterior shear, without and with the stability constraint.
* Tables 6 and 7: the optimized expansion coefficients (flexion DoF) and the
  boundary polynomial's coefficients in powers of t.

Each table is ``(header, rows)``: a list of column names (with units) and a
list of row lists, so that :func:`to_csv` and :func:`to_markdown` print the
same numbers.
"""

from __future__ import annotations

from typing import Sequence

from mjtrunk._io import csv_text

Table = tuple[list[str], list[list]]

TABLE4_COLUMNS = [
    ("mean_velocity_rad_s", "velocity mean (rad/s)"), ("sd_velocity_rad_s", "velocity SD (rad/s)"),
    ("peak_velocity_rad_s", "velocity peak (rad/s)"), ("time_to_peak_velocity_s", "time to peak velocity (s)"),
    ("mean_acceleration_rad_s2", "acceleration mean (rad/s2)"), ("sd_acceleration_rad_s2", "acceleration SD (rad/s2)"),
    ("max_acceleration_rad_s2", "acceleration max (rad/s2)"), ("time_to_max_acceleration_s", "time of max (s)"),
    ("min_acceleration_rad_s2", "acceleration min (rad/s2)"), ("time_to_min_acceleration_s", "time of min (s)"),
    ("work_j", "work (J)"), ("mean_torque_nm", "torque mean (N m)"), ("peak_torque_nm", "torque peak (N m)"),
]


def table4(metrics_by_cost: dict[str, dict]) -> Table:
  """Kinematic/kinetic summary per cost (rows: costs)."""
  header = ["cost"] + [label for _, label in TABLE4_COLUMNS]
  rows = [[cost] + [m[key] for key, _ in TABLE4_COLUMNS] for cost, m in metrics_by_cost.items()]
  return header, rows


def table5(without: dict[str, dict], with_stability: dict[str, dict], side: str = "r_") -> Table:
  """Activations and L5/S1 loads per cost, without and with the constraint.

  Args:
    without, with_stability: ``{cost: mjtrunk activations metrics}``.
    side: muscle-name prefix of the side shown (the other mirrors it).
  """
  costs = list(without)
  muscles = [name for name in next(iter(without.values()))["muscles"] if name.startswith(side)]
  header = ["quantity"] + [f"{cost} {label}" for cost in costs for label in ("without", "with")]
  rows = []
  for name in muscles:
    for stat in ("mean_activation", "peak_activation"):
      rows.append([f"{name} {stat.replace('_', ' ')}"] + [
          src[cost]["muscles"][name][stat] for cost in costs for src in (without, with_stability)])
  for key, label in (("mean_compression_n", "compression mean (N)"), ("peak_compression_n", "compression peak (N)"),
                     ("mean_anterior_shear_n", "anterior shear mean (N)"),
                     ("peak_anterior_shear_n", "anterior shear peak (N)"),
                     ("frames_with_active_stability", "frames with active stability constraint")):
    rows.append([label] + [src[cost][key] for cost in costs for src in (without, with_stability)])
  return header, rows


def table6_coefficients(trajectories: dict) -> Table:
  """Optimized expansion coefficients of the flexion DoF per cost (rad)."""
  n = max(t.coefficients.shape[1] for t in trajectories.values())
  header = ["cost"] + [f"c{k + 1} (rad)" for k in range(n)]
  rows = [[cost] + [float(c) for c in t.coefficients[0]] for cost, t in trajectories.items()]
  return header, rows


def table7_boundary_polynomial(start_rad: float, target_rad: float, duration_s: float) -> Table:
  """Coefficients a_k of P(t) = sum a_k t^k, the rest-to-rest quintic (flexion DoF)."""
  d, T = target_rad - start_rad, duration_s
  coefficients = [start_rad, 0.0, 0.0, 10 * d / T**3, -15 * d / T**4, 6 * d / T**5]
  header = ["coefficient"] + [f"a{k} (rad/s^{k})" for k in range(6)]
  return header, [["P(t)"] + coefficients]


def to_csv(table: Table) -> str:
  header, rows = table
  return csv_text(header, rows)


def _fmt(v) -> str:
  if isinstance(v, bool) or v is None:
    return str(v)
  if isinstance(v, float):
    return f"{v:.4g}"
  return str(v)


def to_markdown(table: Table, title: str = "") -> str:
  header, rows = table
  lines = [f"### {title}", ""] if title else []
  lines.append("| " + " | ".join(header) + " |")
  lines.append("|" + "---|" * len(header))
  lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
  return "\n".join(lines) + "\n"


def markdown_tables(tables: Sequence[tuple[str, Table]]) -> str:
  return "\n".join(to_markdown(t, title) for title, t in tables)
