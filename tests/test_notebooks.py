"""The tutorial notebooks: committed stripped, in sync with notebooks/build.py, and executed.

Each notebook runs in a fresh ``python3`` kernel (ipykernel of this interpreter) with
``MJTRUNK_SMOKE=1`` and ``MUJOCO_GL=egl``; a failing cell (the notebooks assert the paper's
qualitative results) fails the test, and each notebook must finish in under
``NOTEBOOK_LIMIT_S`` seconds. The full-resolution runs (no smoke flag, ~1 min for all) are
marked slow.
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import re
import sys
import time

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
NOTEBOOK_LIMIT_S = 60.0
# Figures (PNG outputs) each notebook must show at least.
MIN_FIGURES = {"01_model": 2, "02_trajectories": 2, "03_static_optimization": 5, "04_reflex_perturbation": 4,
               "05_environment": 1}
REQUIRED = tuple(MIN_FIGURES)
# Attribute access or import of a leading-underscore name (dunders such as __doc__ are allowed).
PRIVATE = re.compile(r"\._(?!_)\w|\bimport\s+_(?!_)|\bfrom\s+\S*\._(?!_)")


def _read(path):
  return nbformat.read(path, as_version=4)


def _build_module():
  spec = importlib.util.spec_from_file_location("notebooks_build", NOTEBOOKS_DIR / "build.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def test_required_notebooks_exist():
  stems = {p.stem for p in NOTEBOOKS}
  assert set(REQUIRED) <= stems, sorted(set(REQUIRED) - stems)


def test_committed_notebooks_match_build_script():
  build = _build_module()
  assert set(build.NOTEBOOKS) == {p.name for p in NOTEBOOKS}
  for path in NOTEBOOKS:
    expected = build.text(build.build(path.name, build.NOTEBOOKS[path.name]))
    assert path.read_text() == expected, f"{path.name} is stale: run notebooks/build.py"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_outputs_stripped_and_public_api(path):
  nb = _read(path)
  nbformat.validate(nb)
  assert nb.metadata["kernelspec"]["name"] == "python3"
  code = [c for c in nb.cells if c.cell_type == "code"]
  assert code and any(c.cell_type == "markdown" for c in nb.cells)
  for cell in code:
    assert cell.outputs == [], f"{path.name}: cell {cell.id} has outputs"
    assert cell.execution_count is None, f"{path.name}: cell {cell.id} has an execution count"
    match = PRIVATE.search(cell.source)
    assert match is None, f"{path.name}: cell {cell.id} uses a private name: {match.group(0)!r}"
  first = code[0].source
  assert 'os.environ.get("MJTRUNK_SMOKE") == "1"' in first and "MUJOCO_GL" in first
  prose = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
  assert "**Paper" in prose and "**mjtrunk" in prose  # states what the paper reports next to what mjtrunk computes


def _outputs(nb, kind):
  return [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if kind in o.get("data", {})]


def _execute(path, tmp_path, cell_timeout_s):
  """Execute a notebook in a fresh python3 kernel; returns (executed notebook, wall time in s)."""
  nb = _read(path)
  # One extra cell reports the kernel's environment and smoke flag (not part of the committed notebook).
  nb.cells.append(nbformat.v4.new_code_cell("import sys; print(sys.prefix); print(SMOKE)"))
  client = nbclient.NotebookClient(nb, timeout=cell_timeout_s, kernel_name="python3",
                                   resources={"metadata": {"path": str(tmp_path)}})
  start = time.perf_counter()
  client.execute()  # raises CellExecutionError on the first failing cell
  elapsed = time.perf_counter() - start
  nbformat.write(nb, tmp_path / path.name)  # executed copy, for inspection
  print(f"{path.name}: {elapsed:.1f} s")
  errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
  assert not errors
  prefix, smoke = nb.cells[-1].outputs[0]["text"].split()
  assert os.path.realpath(prefix) == os.path.realpath(sys.prefix)  # the kernel runs this (venv) interpreter
  figures = len(_outputs(nb, "image/png"))
  assert figures >= MIN_FIGURES.get(path.stem, 1), f"{path.name} shows {figures} figures"
  if path.stem == "04_reflex_perturbation":
    html = [o["data"]["text/html"] for o in _outputs(nb, "text/html")]
    assert any("<video" in h and "base64," in h for h in html), "no embedded video"
  return nb, elapsed, smoke


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes_in_smoke_mode(path, monkeypatch, tmp_path):
  monkeypatch.setenv("MJTRUNK_SMOKE", "1")
  monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
  _, elapsed, smoke = _execute(path, tmp_path, NOTEBOOK_LIMIT_S)
  assert smoke == "True"
  assert elapsed < NOTEBOOK_LIMIT_S, f"{path.name} took {elapsed:.1f} s"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes_in_full(path, monkeypatch, tmp_path):
  monkeypatch.delenv("MJTRUNK_SMOKE", raising=False)
  monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
  _, _, smoke = _execute(path, tmp_path, 600)
  assert smoke == "False"
