"""Gymnasium-Robotics' own env (the Python original) trained by dynagoal's Rust trainer through
``dynagoal.train(env=<callable>)``, beside the native port of the same env, on the same recipe
and seeds: success and env steps/s of each.

    .venv-python/bin/python crates/python/benchmarks/train_python_env.py \\
        --env FetchReach-v4 --epochs 5 --seeds 10 11 12 --out runs/python-env
    (add --reward sparse_negative:0.05 --no-native for the Python env with its form declared)

Per run: the final epoch's test success (the run's own evaluation), the saved policy's success
over ``--episodes`` fresh episodes of the env it trained on (the Python env with
``dynagoal.load_policy``, the port with ``dynagoal eval``'s episode runner via the same
policy), and env steps/s: end to end (``metrics.csv``'s ``env_steps_per_s``: collection,
updates and evaluation) and while collecting (training env steps over ``collect_time_s``).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import dynagoal
from dynagoal import _dynagoal

ROOT = Path(__file__).resolve().parents[3]


def gymnasium_robotics(env_id: str) -> gym.Env:
    """The Python original, with the reference scripts' mujoco enum workaround."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import reference_env  # noqa: F401  (registers gymnasium-robotics' envs, with the shim)

    return gym.make(env_id)


def success_over(policy: dynagoal.Policy, make_env, episodes: int, seed: int) -> float:
    """``dynagoal eval``'s episodes (its reset seeds; success at the last step)."""
    env = make_env()
    successes = 0
    for reset_seed in _dynagoal.evaluation_reset_seeds(seed, episodes):
        observation, _ = env.reset(seed=reset_seed)
        while True:
            action, _ = policy.predict(observation)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                successes += bool(info["is_success"])
                break
    env.close()
    return successes / episodes


def row(label: str, seed: int, run: dynagoal.Run, success: float) -> dict:
    metrics = run.metrics
    steps = np.diff(np.concatenate([[0], metrics["env_steps"]]))
    collecting = steps / metrics["collect_time_s"]
    return {
        "env": label,
        "seed": seed,
        "final_test_success": float(metrics["test_success"][-1]),
        "success": success,
        "steps_per_s": statistics.median(metrics["env_steps_per_s"].tolist()),
        "collect_steps_per_s": statistics.median(collecting.tolist()),
        "wall_time_s": float(metrics["wall_time_s"][-1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="FetchReach-v4")
    parser.add_argument("--preset", default="fetch_reach", help="the task config both use")
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10, 11, 12])
    parser.add_argument("--episodes", type=int, default=100, help="episodes of the final check")
    parser.add_argument("--eval-seed", type=int, default=12345, help="dynagoal eval's default")
    parser.add_argument("--out", type=Path, default=Path("runs/python-env"))
    parser.add_argument("--no-native", action="store_true", help="skip the native port's runs")
    parser.add_argument(
        "--reward",
        metavar="SHAPE:THRESHOLD",
        help="declare the Python env's reward form (e.g. sparse_negative:0.05, Fetch's) instead "
        "of relabelling with its compute_reward",
    )
    args = parser.parse_args()

    print(f"{platform.node()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    reward, label = None, f"gymnasium-robotics {args.env}, its compute_reward"
    if args.reward:
        shape, threshold = args.reward.split(":")
        reward = dynagoal.RewardForm(shape, float(threshold))
        label = f"gymnasium-robotics {args.env}, declared {shape} {threshold}"
    rows = []
    for seed in args.seeds:
        common = dict(preset=args.preset, epochs=args.epochs, seed=seed, quiet=True)
        python_env = lambda: gymnasium_robotics(args.env)  # noqa: E731
        name = "python-declared" if reward else "python"
        run = dynagoal.train(env=python_env, reward=reward,
                             run_dir=args.out / f"{name}__seed{seed}", **common)
        success = success_over(run.policy(), python_env, args.episodes, args.eval_seed)
        rows.append(row(label, seed, run, success))
        print(rows[-1], flush=True)
        if not args.no_native:
            native = dynagoal.train(env=args.env, run_dir=args.out / f"native__seed{seed}",
                                    **common)
            port = lambda: gym.make(f"dynagoal/{args.env}")  # noqa: E731
            success = success_over(native.policy(), port, args.episodes, args.eval_seed)
            rows.append(row(f"dynagoal {args.env}", seed, native, success))
            print(rows[-1], flush=True)
    print()
    print(f"| env | seed | test success, epoch {args.epochs - 1} | success over {args.episodes} "
          "episodes | env steps/s end to end | env steps/s collecting | wall s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['env']} | {r['seed']} | {r['final_test_success']:.2f} | {r['success']:.2f} "
              f"| {r['steps_per_s']:.0f} | {r['collect_steps_per_s']:.0f} | "
              f"{r['wall_time_s']:.0f} |")


if __name__ == "__main__":
    main()
