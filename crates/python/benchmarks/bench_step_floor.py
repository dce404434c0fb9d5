"""Where one FetchPush step's time goes: gymnasium-robotics' env step, dynagoal's env step through
the Python API, and the bare MuJoCo step (``mujoco.mj_step(model, data, nstep=n_substeps)`` on
gymnasium-robotics' own model and data), timed interleaved in one process.

    .venv-python/bin/python crates/python/benchmarks/bench_step_floor.py --env FetchPush-v4

The bare step is the floor under any binding of the same physics: it bounds the speed-up a
faster env wrapper (or vector env) can give over the Python env on the same cores.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import dynagoal

ROOT = Path(__file__).resolve().parents[3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="FetchPush-v4")
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT / "scripts"))
    import reference_env  # noqa: F401  (gymnasium-robotics' envs, with the mujoco enum shim)

    python_env = gym.make(args.env).unwrapped
    rust_env = gym.make(f"dynagoal/{args.env}").unwrapped
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 4)).astype(np.float32)

    def per_step(work) -> float:
        started = time.perf_counter()
        for action in actions:
            work(action)
        return (time.perf_counter() - started) / len(actions)

    def bare_step(_action) -> None:
        mujoco.mj_step(python_env.model, python_env.data, nstep=python_env.n_substeps)

    times: dict[str, list[float]] = {"gymnasium-robotics env step": [], "dynagoal env step": [], "bare mj_step": []}
    for repeat in range(args.repeats):
        python_env.reset(seed=repeat)
        rust_env.reset(seed=repeat)
        times["gymnasium-robotics env step"].append(per_step(python_env.step))
        times["dynagoal env step"].append(per_step(rust_env.step))
        python_env.reset(seed=repeat)
        times["bare mj_step"].append(per_step(bare_step))
    print(f"{args.env}: {args.steps} steps x {args.repeats} repeats, n_substeps {python_env.n_substeps}")
    for name, values in times.items():
        each = ", ".join(f"{value * 1e6:.0f}" for value in values)
        print(f"{name:30s} {statistics.median(values) * 1e6:6.0f} us a step (median)  [{each}]")


if __name__ == "__main__":
    main()
