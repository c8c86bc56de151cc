"""Check that MJX accepts the trunk model and matches C MuJoCo (optional; needs ``pip install mujoco-mjx``).

Not part of ``make test`` (MJX pulls in JAX, several hundred MB). Run:
``python benchmarks/check_mjx.py`` in an environment with mujoco-mjx installed.
"""

from __future__ import annotations

import pathlib
import sys

import mujoco
import numpy as np

MODEL = pathlib.Path(__file__).resolve().parents[1] / "models" / "trunk18.xml"


def main() -> int:
  try:
    from mujoco import mjx
  except ImportError as e:
    print(f"mujoco-mjx is not installed ({e}); nothing to check")
    return 0
  m = mujoco.MjModel.from_xml_path(str(MODEL))
  mx = mjx.put_model(m)
  d = mujoco.MjData(m)
  d.qpos[:] = [np.cos(0.3), 0.0, np.sin(0.3), 0.0]  # 34 deg flexion: the posterior wraps are engaged
  d.ctrl[:] = 0.2
  mujoco.mj_forward(m, d)
  dx = mjx.forward(mx, mjx.put_data(m, d))
  rows = [("tendon lengths (m)", np.asarray(dx.ten_length), d.ten_length),
          ("qfrc_actuator (N m)", np.asarray(dx.qfrc_actuator), d.qfrc_actuator)]
  dx = mjx.step(mx, dx)
  mujoco.mj_step(m, d)
  rows.append(("qpos after one step", np.asarray(dx.qpos), d.qpos))
  for name, a, b in rows:
    print(f"{name:24s} max |MJX - C| = {np.abs(a - b).max():.2e}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
