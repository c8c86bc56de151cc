"""Helpers shared by the subcommands: JSON printing and argument types."""

from __future__ import annotations

import json
import sys
from typing import Any

from mjtrunk._io import to_jsonable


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
