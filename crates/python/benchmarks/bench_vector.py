"""Env steps/s of dynagoal's Rust vector env beside Gymnasium's AsyncVectorEnv over
gymnasium-robotics' env, at the same N, in one run (random actions, autoreset on).

    .venv-python/bin/python crates/python/benchmarks/bench_vector.py --env FetchPush-v4 --num-envs 8

Prints one line per side and their ratio; both sides step the same number of env steps.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path
import time

import gymnasium as gym
import numpy as np


def steps_per_second(envs, steps: int, repeats: int) -> list[float]:
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    shape = envs.action_space.shape
    actions = rng.uniform(-1, 1, (16, *shape)).astype(np.float32)
    for t in range(20):  # warm-up: pages, caches, the worker processes' first steps
        envs.step(actions[t % 16])
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for t in range(steps):
            envs.step(actions[t % 16])
        rates.append(steps * envs.num_envs / (time.perf_counter() - start))
    return rates


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="FetchPush-v4")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=300, help="vector steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    import dynagoal

    gym.register_envs(dynagoal)
    # gymnasium-robotics' envs with the mujoco enum workaround of the reference venv
    # (scripts/reference_env.py; without it Fetch envs fail at construction with numpy 2).
    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "scripts"))
    import reference_env  # noqa: F401
    n = args.num_envs
    print(f"{args.env}, N={n}, {os.cpu_count()} CPUs ({cpu_name()}), "
          f"{args.steps} vector steps x {args.repeats} repeats")
    ours = gym.make_vec(f"dynagoal/{args.env}", num_envs=n)
    rust = steps_per_second(ours, args.steps, args.repeats)
    ours.close()
    theirs = gym.vector.AsyncVectorEnv([lambda: gym.make(args.env) for _ in range(n)])
    python = steps_per_second(theirs, args.steps, args.repeats)
    theirs.close()
    med = lambda rates: float(np.median(rates))  # noqa: E731
    print(f"dynagoal make_vec (Rust threads): {med(rust):8.0f} env steps/s  {[round(r) for r in rust]}")
    print(f"gymnasium AsyncVectorEnv (gymnasium-robotics): {med(python):8.0f} env steps/s  {[round(r) for r in python]}")
    print(f"ratio: {med(rust) / med(python):.2f}x")


if __name__ == "__main__":
    main()
