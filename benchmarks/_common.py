"""Shared helpers for the benchmark scripts: timing and result tables."""

from __future__ import annotations

import datetime
import pathlib
import platform
import statistics
import time
from typing import Callable

RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def _wall_times(fn: Callable[[], object], repeats: int) -> list[float]:
  times = []
  for _ in range(repeats):
    t0 = time.perf_counter()
    fn()
    times.append(time.perf_counter() - t0)
  return times


def best_of(fn: Callable[[], object], repeats: int = 5) -> float:
  """Minimum wall time of ``repeats`` calls, s (the least noisy estimate on a shared machine)."""
  return min(_wall_times(fn, repeats))


def median_of(fn: Callable[[], object], repeats: int = 5) -> float:
  """Median wall time of ``repeats`` calls, s."""
  return statistics.median(_wall_times(fn, repeats))


def machine() -> str:
  return f"{platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}"


def save(topic: str, text: str) -> pathlib.Path:
  """Print a finished Markdown table and save it as ``benchmarks/results/<topic>.md``."""
  print(text)
  RESULTS.mkdir(exist_ok=True)
  path = RESULTS / f"{topic}.md"
  path.write_text(text)
  return path


def report(topic: str, title: str, header: list[str], rows: list[list[object]], notes: str = "") -> str:
  """Print a Markdown table and save it to ``benchmarks/results/<topic>.md``."""
  def fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)
  lines = [f"### {title}", "", f"{datetime.date.today().isoformat()} · {machine()}", "",
           "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
  lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
  if notes:
    lines += ["", notes]
  text = "\n".join(lines) + "\n"
  save(topic, text)
  return text
