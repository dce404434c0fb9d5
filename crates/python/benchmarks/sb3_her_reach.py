"""stable-baselines3's SAC + HER on ``dynagoal/FetchReach-v4`` beside the same on gymnasium-robotics'
own ``FetchReach-v4``: env steps to 90% success, final success and env steps/s, per seed.

    "$(scripts/torch_reference_venv.sh)" crates/python/benchmarks/sb3_her_reach.py \\
        --seeds 10 11 12 --steps 20000 --eval-every 2000 --eval-episodes 20 --normalize --stop-at 0.9

Run with the torch venv after installing dynagoal into it (``PYTHON=... scripts/python_install.sh``).
The recipe is rl-baselines3-zoo's SAC hyperparameters for FetchReach (batch 256, gamma 0.95,
learning rate 1e-3, 1,000 learning starts, ``net_arch=[64, 64]``, one critic, automatic entropy,
HER with 4 sampled goals, strategy ``future``), its 20k-step budget and, with ``--normalize``, its
``normalize: True`` (VecNormalize of observations and rewards, gamma 0.95; the HER buffer keeps
raw values and normalises what it samples). The same for both envs, so the comparison is of the
envs, not of the recipe. Evaluation: deterministic actions on a separate env of the same kind
(observations through the training run's normaliser, frozen), success =
``info["is_success"]`` at an episode's last step. ``--stop-at`` ends a run at the first
evaluation at or above that success (the steps to it are the figure wanted; saves CPU).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[3]


def make(kind: str) -> gym.Env:
    if kind == "dynagoal":
        import dynagoal

        gym.register_envs(dynagoal)
        return gym.make("dynagoal/FetchReach-v4")
    sys.path.insert(0, str(ROOT / "scripts"))
    import reference_env  # noqa: F401  (registers gymnasium-robotics' envs, with the shim)

    return gym.make("FetchReach-v4")


def success_rate(model, env: gym.Env, episodes: int, seed: int, normaliser=None) -> float:
    successes = 0
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        while True:
            seen = normaliser.normalize_obs(observation) if normaliser is not None else observation
            action, _ = model.predict(seen, deterministic=True)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                successes += int(info["is_success"])
                break
    return successes / episodes


def one_run(kind: str, seed: int, args: argparse.Namespace) -> dict:
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer

    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    env = DummyVecEnv([lambda: make(kind)])
    normaliser = VecNormalize(env, gamma=0.95) if args.normalize else None
    evaluation_env = make(kind)
    model = SAC(
        "MultiInputPolicy",
        normaliser if normaliser is not None else env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        buffer_size=1_000_000,
        batch_size=256,
        gamma=0.95,
        learning_rate=1e-3,
        learning_starts=1000,
        ent_coef="auto",
        policy_kwargs=dict(net_arch=[64, 64], n_critics=1),
        seed=seed,
        device="cpu",
    )
    curve = []
    train_seconds = 0.0
    while model.num_timesteps < args.steps:
        started = time.perf_counter()
        model.learn(args.eval_every, reset_num_timesteps=False)
        train_seconds += time.perf_counter() - started
        # Evaluation seeds far from training's, different per evaluation, the same for both envs.
        evaluation_seed = 1_000_000 * (seed + 1) + model.num_timesteps
        if normaliser is not None:
            normaliser.training = False
        success = success_rate(model, evaluation_env, args.eval_episodes, evaluation_seed, normaliser)
        if normaliser is not None:
            normaliser.training = True
        curve.append((model.num_timesteps, success))
        print(f"{kind} seed {seed}: {curve[-1][0]} steps, success {curve[-1][1]:.2f}", flush=True)
        if args.stop_at is not None and success >= args.stop_at:
            break
    to_ninety = next((steps for steps, success in curve if success >= 0.9), None)
    return {
        "env": kind,
        "seed": seed,
        "curve": curve,
        "steps_to_0.9": to_ninety,
        "final_success": curve[-1][1],
        "normalize": args.normalize,
        "train_env_steps_per_s": model.num_timesteps / train_seconds,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10, 11, 12])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--envs", nargs="+", default=["dynagoal", "gymnasium-robotics"],
                        choices=["dynagoal", "gymnasium-robotics"])
    parser.add_argument("--normalize", action="store_true", help="rl-zoo's normalize: True")
    parser.add_argument("--stop-at", type=float, help="end a run at the first evaluation >= this")
    parser.add_argument("--json", type=Path, help="also write every run's curve here")
    args = parser.parse_args()

    import stable_baselines3
    import torch

    print(f"stable-baselines3 {stable_baselines3.__version__}, torch {torch.__version__}, "
          f"{platform.processor() or platform.machine()}", flush=True)
    runs = [one_run(kind, seed, args) for seed in args.seeds for kind in args.envs]
    print("\n| env | steps to 0.9 (per seed) | final success (per seed) | train env steps/s (median) |")
    print("|---|---|---|---|")
    for kind in args.envs:
        mine = [run for run in runs if run["env"] == kind]
        print(f"| {kind} | {', '.join(str(run['steps_to_0.9']) for run in mine)} "
              f"| {', '.join(format(run['final_success'], '.2f') for run in mine)} "
              f"| {statistics.median(run['train_env_steps_per_s'] for run in mine):.0f} |")
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1))


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
