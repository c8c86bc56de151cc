"""Helpers shared by the subcommands: JSON printing and argument types."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np


def to_jsonable(obj: Any) -> Any:
  """Numpy scalars/arrays -> Python; non-finite floats -> None (valid JSON)."""
  if isinstance(obj, dict):
    return {str(k): to_jsonable(v) for k, v in obj.items()}
  if isinstance(obj, (list, tuple)):
    return [to_jsonable(v) for v in obj]
  if isinstance(obj, np.ndarray):
    return to_jsonable(obj.tolist())
  if isinstance(obj, (np.bool_, bool)):
    return bool(obj)
  if isinstance(obj, (np.integer,)):
    return int(obj)
  if isinstance(obj, (float, np.floating)):
    return float(obj) if math.isfinite(obj) else None
  return obj


def print_json(obj: Any) -> None:
  json.dump(to_jsonable(obj), sys.stdout, indent=2)
  sys.stdout.write("\n")


def print_table(rows: dict[str, Any]) -> None:
  """Human-readable ``key: value`` lines for a flat dict."""
  width = max(len(k) for k in rows) if rows else 0
  for key, value in rows.items():
    if isinstance(value, float):
      value = f"{value:.6g}"
    print(f"{key:<{width}}  {value}")
