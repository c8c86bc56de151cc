"""Atomic file output: results are written to a temporary file and renamed."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import pathlib
import tempfile
from typing import Any, Iterable, Iterator, Sequence

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[pathlib.Path]:
  """A temporary path beside ``path`` (same suffix) that replaces ``path`` on success.

  Write to the yielded path; when the block ends without an exception it is
  renamed onto ``path``, otherwise it is removed and ``path`` is untouched.
  """
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix or ".tmp")
  os.close(fd)
  tmp = pathlib.Path(tmp)
  try:
    yield tmp
    os.replace(tmp, path)
  except BaseException:
    tmp.unlink(missing_ok=True)
    raise


def write_text_atomic(path: str | os.PathLike, text: str) -> pathlib.Path:
  """Write ``text`` to ``path`` via a temporary file in the same folder."""
  with atomic_path(path) as tmp:
    with open(tmp, "w", newline="") as f:
      f.write(text)
  return pathlib.Path(path)


def write_json_atomic(path: str | os.PathLike, obj: Any) -> pathlib.Path:
  """Write ``obj`` as JSON (numpy values converted, NaN as null) atomically."""
  return write_text_atomic(path, json.dumps(to_jsonable(obj), indent=2) + "\n")


def csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
  """CSV text of a header and rows (floats in repr precision)."""
  buf = io.StringIO()
  writer = csv.writer(buf, lineterminator="\n")
  writer.writerow(header)
  for row in rows:
    writer.writerow([repr(float(v)) if isinstance(v, float) else v for v in row])
  return buf.getvalue()


def write_csv_atomic(path: str | os.PathLike, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> pathlib.Path:
  return write_text_atomic(path, csv_text(header, rows))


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
  if isinstance(obj, np.integer):
    return int(obj)
  if isinstance(obj, (float, np.floating)):
    return float(obj) if math.isfinite(obj) else None
  return obj
