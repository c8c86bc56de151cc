"""Run the baseline policy (feed-forward + spindle reflex) and a random policy on the trunk tasks.

Usage::

  .venv/bin/python examples/env_baseline.py                      # all tasks, 3 episodes each
  .venv/bin/python examples/env_baseline.py --task stabilize --delay 0.015 --episodes 5

Prints the mean (and min..max) undiscounted return of both policies per task;
an episode of ``n`` control steps has a return of at most ``n`` (rewards in
[0, 1]): track 150, flex 200, stabilize 200 with the default time limits.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from mjtrunk import env
from mjtrunk.env import baseline
from mjtrunk.errors import InputError


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--task", choices=env.ALL_TASKS, action="append",
                      help="task to run (repeatable; default all)")
  parser.add_argument("--episodes", type=int, default=3, help="episodes per policy (default 3)")
  parser.add_argument("--seed", type=int, default=0, help="task and random-policy seed (default 0)")
  parser.add_argument("--delay", type=float, default=0.0, help="proprioceptive delay, s (default 0)")
  parser.add_argument("--gain", type=float, default=150.0, help="spindle gain G_s (default 150)")
  args = parser.parse_args(argv)
  if args.episodes < 1:
    print("error: --episodes: expected a positive integer", file=sys.stderr)
    return 2
  print("| task | steps/episode | baseline return | random return |")
  print("|---|---|---|---|")
  for task in args.task or env.ALL_TASKS:
    try:
      environment = env.load(task, task_kwargs={"random": args.seed, "proprioceptive_delay_s": args.delay})
      policy = baseline.BaselinePolicy(environment, gain=args.gain)
    except InputError as error:
      print(f"error: {error}", file=sys.stderr)
      return 2
    steps = int(environment._step_limit)  # pylint: disable=protected-access
    ours = [baseline.episode_return(environment, policy) for _ in range(args.episodes)]
    rand = baseline.random_policy(environment.action_spec(), args.seed)
    theirs = [baseline.episode_return(environment, rand) for _ in range(args.episodes)]
    fmt = lambda r: f"{np.mean(r):.1f} ({min(r):.1f}..{max(r):.1f})"  # noqa: E731
    print(f"| {task} | {steps} | {fmt(ours)} | {fmt(theirs)} |")
  return 0


if __name__ == "__main__":
  sys.exit(main())
