"""Parameter sweeps and Monte Carlo studies: serial, process pool or Ray.

A sweep file (TOML) names a base scenario and axes over any scenario field
(key paths as in :mod:`mjtrunk.scenario`, list indices allowed)::

    name = "gain-delay"
    base = "case4_gain.toml"        # relative to the sweep file; or an inline [base] table
    seed = 0                        # seeds the random design

    [grid]                          # values lists: the Cartesian product, in the order written
    "reflex.gain" = [0, 100, 150, 200]
    "reflex.delay_ms" = [0, 15, 30, 50]

    [random]                        # ranges with a seeded Latin hypercube design
    samples = 32
    [random.ranges]
    "body.mass_kg" = [25, 50]
    "perturbation[0].moment_nm[1]" = [10, 60]

With both ``grid`` and ``random``, every grid point is crossed with every
random sample. Every run is validated before any is started, so a bad axis
name or range fails at once with the clean one-line error.

Results (``OUT/results.csv``) have one row per run: ``run_id`` (a hash of the
run's full scenario), the axis values, the seed, ``plan_key``, the metrics of
``mjtrunk simulate`` and the injury flags. Rows are appended, one complete
line per write, as runs finish; re-running the same command skips runs whose
``run_id`` is already there, so a killed sweep loses at most the runs in
flight. ``OUT/aggregate.json`` and ``OUT/report.md`` give the probability of
exceeding each injury limit with a Wilson 95% interval, and ``OUT/figures``
a heat map of the final angle error over the first two grid axes.

Plans (trajectory + feed-forward activations) are computed once per distinct
planning input in the parent process and shared with the runs that need
them; workers compile each distinct model once (cached per worker process).
Each run is deterministic, so every backend gives the same table.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
import os
import pathlib
import sys
from typing import Any, Iterable

import numpy as np

from mjtrunk import experiments, scenario as scenario_mod
from mjtrunk._io import write_json_atomic, write_text_atomic
from mjtrunk.errors import InputError
from mjtrunk.report import injury

if sys.version_info >= (3, 11):
  import tomllib
else:  # pragma: no cover
  import tomli as tomllib

BACKENDS = ("serial", "process", "ray")
RESULTS_FILE = "results.csv"


@dataclasses.dataclass(frozen=True)
class Run:
  """One run of a sweep: its id, axis values and validated scenario."""

  run_id: str
  params: dict[str, Any]
  scenario: scenario_mod.Scenario

  @property
  def seed(self) -> int:
    return int(self.scenario["seed"])


@dataclasses.dataclass(frozen=True)
class Sweep:
  name: str
  base: scenario_mod.Scenario
  grid: dict[str, list]
  ranges: dict[str, tuple[float, float]]
  samples: int
  seed: int

  @property
  def axes(self) -> list[str]:
    return list(self.grid) + [k for k in self.ranges if k not in self.grid]


def run_id_of(s: scenario_mod.Scenario) -> str:
  """A stable 16-hex-digit hash of a run's full scenario."""
  canonical = json.dumps(s.to_dict(), sort_keys=True, separators=(",", ":"))
  return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def _check_axis(path: str) -> None:
  field = scenario_mod.field_at(path)
  if field is None or path in ("name", "description"):
    raise InputError(f"{path}: not a scenario field; expected a key path such as reflex.gain "
                     "or perturbation[0].moment_nm[1]")


def from_dict(table: dict, base_dir: pathlib.Path = pathlib.Path(".")) -> Sweep:
  """Validate a parsed sweep table (see the module docstring)."""
  if not isinstance(table, dict):
    raise InputError("sweep: expected a table")
  allowed = {"name", "description", "base", "seed", "grid", "random"}
  for key in table:
    if key not in allowed:
      raise InputError(f"{key}: unknown key; expected one of {', '.join(sorted(allowed))}")
  base = table.get("base", {})
  if isinstance(base, str):
    path = (base_dir / base).resolve()
    base_scenario = scenario_mod.load(path)
  elif isinstance(base, dict):
    base_scenario = scenario_mod.from_dict(base)
  else:
    raise InputError("base: expected a scenario file name or an inline table")
  if base_scenario["vary"]:
    raise InputError("base.vary: a sweep's base scenario must not have a vary table; put the axes in [grid]")
  seed = table.get("seed", 0)
  if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
    raise InputError(f"seed: expected an integer >= 0, got {seed!r}")
  grid = table.get("grid", {})
  if not isinstance(grid, dict):
    raise InputError("grid: expected a table of key path -> list of values")
  for path, values in grid.items():
    _check_axis(path)
    if not isinstance(values, list) or not values:
      raise InputError(f"grid.{path}: expected a non-empty list of values")
  random = table.get("random", {})
  if not isinstance(random, dict):
    raise InputError("random: expected a table with samples and ranges")
  for key in random:
    if key not in ("samples", "ranges", "design"):
      raise InputError(f"random.{key}: unknown key; expected one of design, ranges, samples")
  if random.get("design", "lhs") != "lhs":
    raise InputError(f"random.design: expected 'lhs', got {random.get('design')!r}")
  ranges = {}
  for path, bounds in random.get("ranges", {}).items():
    _check_axis(path)
    if path in grid:
      raise InputError(f"random.ranges.{path}: already a grid axis")
    if (not isinstance(bounds, list) or len(bounds) != 2
        or any(isinstance(b, bool) or not isinstance(b, (int, float)) or not math.isfinite(b) for b in bounds)
        or not bounds[0] < bounds[1]):
      raise InputError(f"random.ranges.{path}: expected [low, high] with low < high, got {bounds!r}")
    for bound in bounds:  # the ends must be valid values of the field
      try:
        base_scenario.replace({path: float(bound)})
      except InputError as e:
        raise InputError(f"random.ranges.{path}: {bound!r} is out of range ({e})") from None
    ranges[path] = (float(bounds[0]), float(bounds[1]))
  samples = random.get("samples", 0 if not ranges else None)
  if ranges and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
    raise InputError(f"random.samples: expected an integer >= 1, got {samples!r}")
  if not ranges and random.get("samples"):
    raise InputError("random.ranges: expected at least one range when random.samples is given")
  name = table.get("name", "sweep")
  if not isinstance(name, str) or not scenario_mod._NAME_RE.match(name):
    raise InputError("name: expected 1-80 letters, digits, '-', '_' or '.'")
  return Sweep(name, base_scenario, grid, ranges, samples or 0, seed)


def load(path: str | os.PathLike) -> Sweep:
  path = pathlib.Path(path)
  if not path.is_file():
    raise FileNotFoundError(f"sweep: no such file {path}")
  try:
    table = tomllib.loads(path.read_text(encoding="utf-8", errors="replace"))
  except tomllib.TOMLDecodeError as e:
    raise InputError(f"sweep {path.name}: invalid TOML: {str(e).splitlines()[0]}") from None
  return from_dict(table, path.parent)


def latin_hypercube(n: int, ranges: dict[str, tuple[float, float]], seed: int) -> list[dict[str, float]]:
  """A seeded Latin hypercube of ``n`` points over ``ranges`` (scipy.stats.qmc)."""
  from scipy.stats import qmc
  unit = qmc.LatinHypercube(d=len(ranges), seed=np.random.default_rng(seed)).random(n)
  lows = np.array([lo for lo, _ in ranges.values()])
  highs = np.array([hi for _, hi in ranges.values()])
  points = qmc.scale(unit, lows, highs)
  return [dict(zip(ranges, map(float, row))) for row in points]


def expand(sweep: Sweep) -> list[Run]:
  """All runs of a sweep, validated (raises InputError before anything runs)."""
  import itertools
  grid_points = [dict(zip(sweep.grid, combo)) for combo in itertools.product(*sweep.grid.values())]
  random_points = latin_hypercube(sweep.samples, sweep.ranges, sweep.seed) if sweep.ranges else [{}]
  runs, seen = [], set()
  for g in grid_points:
    for r in random_points:
      params = {**g, **r}
      s = sweep.base.replace(params)
      run_id = run_id_of(s)
      if run_id in seen:
        continue
      seen.add(run_id)
      runs.append(Run(run_id, params, s))
  return runs


# --------------------------------------------------------------------------
# Execution.
# --------------------------------------------------------------------------

def _execute(scenario_data: dict, plan) -> dict:
  """Worker entry point: one run -> its metrics row (plain Python types)."""
  return experiments.sweep_metrics(scenario_mod.Scenario(scenario_data), plan)


def _execute_chunk(items: list[tuple[str, dict]], plan) -> list[tuple[str, dict]]:
  return [(run_id, _execute(data, plan)) for run_id, data in items]


def _plans_for(runs: list[Run], progress: bool) -> tuple[dict[str, Any], dict[str, str]]:
  """Compute each distinct plan once; returns (plans by key, plan key by run id)."""
  from tqdm.auto import tqdm
  keys = {r.run_id: experiments.plan_key(r.scenario) for r in runs}
  plans: dict[str, Any] = {}
  first = {}
  for r in runs:
    first.setdefault(keys[r.run_id], r)
  for key, r in tqdm(first.items(), desc="plans", unit="plan", disable=not progress):
    plans[key] = experiments.make_plan(r.scenario)
  return plans, keys


def _read_done(path: pathlib.Path) -> set[str]:
  """Run ids already in the results file; a torn last line (killed mid-write) is dropped."""
  if not path.exists():
    return set()
  text = path.read_text()
  if text and not text.endswith("\n"):
    text = text[: text.rfind("\n") + 1]
    write_text_atomic(path, text)
  rows = list(csv.DictReader(io.StringIO(text)))
  return {row["run_id"] for row in rows}


class _Appender:
  """Appends complete CSV lines to the results file, one ``os.write`` per row."""

  def __init__(self, path: pathlib.Path, header: list[str]):
    self.path, self.header = path, header
    if not path.exists() or path.stat().st_size == 0:
      write_text_atomic(path, self._line(header))
    else:
      with path.open() as f:
        existing = next(csv.reader(f))
      if existing != header:
        raise InputError(f"{path}: an existing results file has other columns; choose another --out")
    self.fd = os.open(path, os.O_WRONLY | os.O_APPEND)

  @staticmethod
  def _line(values) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()

  def append(self, row: dict) -> None:
    os.write(self.fd, self._line([_cell(row.get(k)) for k in self.header]).encode())
    os.fsync(self.fd)

  def close(self) -> None:
    os.close(self.fd)


def _cell(v):
  if isinstance(v, float):
    return repr(v)
  if isinstance(v, (list, tuple)):
    return json.dumps(v)
  return "" if v is None else v


def _header(sweep: Sweep) -> list[str]:
  return ["run_id", *sweep.axes, "seed", "plan_key", *experiments.SWEEP_METRIC_KEYS]


def run(sweep: Sweep, out_dir: str | os.PathLike, backend: str = "process", workers: int | None = None,
        address: str | None = None, progress: bool = True) -> pathlib.Path:
  """Run (or resume) a sweep into ``out_dir``; returns the results file.

  Args:
    sweep: from :func:`load` or :func:`from_dict`.
    out_dir: output folder (created).
    backend: ``"serial"``, ``"process"`` (a process pool; the default, no
      extra dependencies) or ``"ray"`` (``pip install mjtrunk[ray]``).
    workers: worker processes (default: the CPU count).
    address: Ray cluster address (default ``RAY_ADDRESS`` or a local instance).
  """
  from tqdm.auto import tqdm
  if backend not in BACKENDS:
    raise InputError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
  if workers is not None and workers < 1:
    raise InputError(f"workers: expected an integer >= 1, got {workers}")
  runs = expand(sweep)
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  results = out / RESULTS_FILE
  header = _header(sweep)
  done = _read_done(results)
  todo = [r for r in runs if r.run_id not in done]
  appender = _Appender(results, header)
  try:
    if todo:
      plans, keys = _plans_for(todo, progress)
      bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc=f"sweep {sweep.name} [{backend}]",
                 unit="run", disable=not progress)
      by_id = {r.run_id: r for r in todo}

      def record(run_id: str, metrics: dict) -> None:
        r = by_id[run_id]
        appender.append({"run_id": run_id, **r.params, "seed": r.seed, "plan_key": keys[run_id], **metrics})
        bar.update(1)

      if backend == "serial":
        for r in todo:
          record(r.run_id, _execute(r.scenario.to_dict(), plans[keys[r.run_id]]))
      elif backend == "process":
        _run_process(todo, plans, keys, workers, record)
      else:
        _run_ray(todo, plans, keys, workers, address, record)
      bar.close()
  finally:
    appender.close()
  aggregate(sweep, out)
  return results


def _chunks(todo: list[Run], keys: dict[str, str], n_chunks: int) -> list[tuple[str, list[tuple[str, dict]]]]:
  """Runs grouped by plan, split into about ``n_chunks`` chunks (each with one plan)."""
  groups: dict[str, list[Run]] = {}
  for r in todo:
    groups.setdefault(keys[r.run_id], []).append(r)
  size = max(1, math.ceil(len(todo) / max(1, n_chunks)))
  chunks = []
  for key, group in groups.items():
    for i in range(0, len(group), size):
      chunks.append((key, [(r.run_id, r.scenario.to_dict()) for r in group[i:i + size]]))
  return chunks


def _run_process(todo, plans, keys, workers, record) -> None:
  workers = workers or os.cpu_count() or 1
  method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
  # Chunks of a few runs amortise sending the plan; 4 chunks per worker keep the load balanced.
  chunks = _chunks(todo, keys, 4 * workers)
  with concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(method)) as pool:
    futures = [pool.submit(_execute_chunk, items, plans[key]) for key, items in chunks]
    for future in concurrent.futures.as_completed(futures):
      for run_id, metrics in future.result():
        record(run_id, metrics)


def _run_ray(todo, plans, keys, workers, address, record) -> None:
  try:
    import ray
  except ImportError:
    raise InputError("backend: 'ray' needs Ray; install it with pip install 'mjtrunk[ray]'") from None
  started_here = not ray.is_initialized()
  if started_here:
    address = address or os.environ.get("RAY_ADDRESS")
    kwargs = {"address": address} if address else {"num_cpus": workers or os.cpu_count(),
                                                   "include_dashboard": False}
    ray.init(log_to_driver=False, **kwargs)
  try:
    remote_chunk = ray.remote(_execute_chunk)
    plan_refs = {key: ray.put(plan) for key, plan in plans.items()}
    n_workers = workers or int(ray.cluster_resources().get("CPU", 1))
    pending = [remote_chunk.remote(items, plan_refs[key]) for key, items in _chunks(todo, keys, 4 * n_workers)]
    while pending:
      ready, pending = ray.wait(pending, num_returns=1)
      for run_id, metrics in ray.get(ready[0]):
        record(run_id, metrics)
  finally:
    if started_here:
      ray.shutdown()


# --------------------------------------------------------------------------
# Aggregation.
# --------------------------------------------------------------------------

def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
  """Wilson score interval of a binomial proportion (95% by default)."""
  if n == 0:
    return (float("nan"), float("nan"))
  p = successes / n
  denom = 1 + z * z / n
  centre = (p + z * z / (2 * n)) / denom
  half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
  return (max(0.0, centre - half), min(1.0, centre + half))


def read_results(out_dir: str | os.PathLike) -> list[dict]:
  with (pathlib.Path(out_dir) / RESULTS_FILE).open() as f:
    return list(csv.DictReader(f))


def aggregate(sweep: Sweep, out_dir: str | os.PathLike) -> dict:
  """Exceedance probabilities with Wilson intervals, a heat map, and a report."""
  out = pathlib.Path(out_dir)
  rows = read_results(out)
  n = len(rows)
  summary: dict[str, Any] = {"name": sweep.name, "runs": n, "axes": sweep.axes, "exceedance": {}}
  for limit in injury.LIMITS:
    column = f"exceeds_{limit}"
    k = sum(row.get(column) == "True" for row in rows)
    lo, hi = wilson_interval(k, n)
    summary["exceedance"][limit] = {"count": k, "probability": k / n if n else float("nan"),
                                    "ci95": [lo, hi], "limit_n": injury.LIMITS[limit][1]}
  diverged = sum(row.get("diverged") == "True" for row in rows)
  summary["diverged_runs"] = diverged
  write_json_atomic(out / "aggregate.json", summary)
  figures = out / "figures"
  grid_axes = list(sweep.grid)
  if len(grid_axes) >= 2 and n:
    figures.mkdir(exist_ok=True)
    _heatmap(rows, grid_axes[0], grid_axes[1], "final_angle_error_rad", figures / "heatmap_final_angle_error.png")
  lines = [f"# Sweep {sweep.name}", "", f"{n} runs over {', '.join(sweep.axes) or 'no axes'}; "
           f"{diverged} diverged.", "", "| limit | runs above | probability | 95% CI (Wilson) |", "|---|---|---|---|"]
  for limit, e in summary["exceedance"].items():
    lines.append(f"| {limit.replace('_', ' ')} ({e['limit_n']:.0f} N) | {e['count']} | {e['probability']:.3f} | "
                 f"[{e['ci95'][0]:.3f}, {e['ci95'][1]:.3f}] |")
  lines += ["", "Files: `results.csv` (a row per run), `aggregate.json`, `figures/`."]
  write_text_atomic(out / "report.md", "\n".join(lines) + "\n")
  return summary


def _heatmap(rows: list[dict], x_axis: str, y_axis: str, metric: str, path: pathlib.Path) -> None:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  xs = sorted({float(r[x_axis]) for r in rows})
  ys = sorted({float(r[y_axis]) for r in rows})
  grid = np.full((len(ys), len(xs)), np.nan)
  counts = np.zeros_like(grid)
  for r in rows:
    i, j = ys.index(float(r[y_axis])), xs.index(float(r[x_axis]))
    value = float(r[metric]) if r[metric] not in ("", "None") else np.nan
    grid[i, j] = value if counts[i, j] == 0 else grid[i, j] + value
    counts[i, j] += 1
  grid = grid / np.maximum(counts, 1)
  fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
  im = ax.imshow(grid, origin="lower", aspect="auto", cmap="coolwarm")
  ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
  ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
  ax.set_xlabel(x_axis)
  ax.set_ylabel(y_axis)
  for i in range(len(ys)):
    for j in range(len(xs)):
      if np.isfinite(grid[i, j]):
        ax.text(j, i, f"{grid[i, j]:.3f}", ha="center", va="center", fontsize=8)
  fig.colorbar(im, ax=ax, label=metric)
  ax.set_title(f"{metric} over {x_axis} x {y_axis}")
  fig.tight_layout()
  tmp = path.with_name(f".{path.name}.tmp.png")
  fig.savefig(tmp)
  plt.close(fig)
  os.replace(tmp, path)
