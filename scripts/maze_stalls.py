"""Does a maze policy stall? Runs a saved AntMaze or PointMaze policy in `dynagoal/<env>` through
the Python API, by its mean action and by sampled actions, and counts the failed episodes in
which the agent stood still for the second half.

    .venv-python/bin/python scripts/maze_stalls.py RUN_DIR [--episodes 40] [--seed 0]

(the venv from scripts/python_venv.sh with `scripts/python_install.sh` run in it). It reads the
env and its kwargs from RUN_DIR/config.toml, as `dynagoal eval` does. Per mode it prints the
success rate, the median path length of the agent's x, y (the maze envs' achieved goal) over
each episode's second half, and how many failures that ran to the time limit moved less than
`--still` metres in it (a flipped Ant's episode ends early and is counted apart), and per step
how much the mean action changes and how far the action taken is from it. A
SAC policy whose mean action has a fixed point shows it here: its failures stand still while
the same policy's sampled actions keep moving (docs/results.md, "AntMaze_UMaze-v5 as
registered").
"""

from __future__ import annotations

import argparse
import pathlib
import tomllib
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import dynagoal


@dataclass
class Episode:
    success: bool
    terminated_without_success: bool
    second_half_path_m: float
    # RMS over action dimensions, mean over steps: how far the mean action moves from one step
    # to the next, and how far the action taken is from the mean (0 when acting by the mean).
    mean_action_change: float
    action_from_mean: float


def run_episode(env: gym.Env, policy: dynagoal.Policy, seed: int, deterministic: bool) -> Episode:
    observation, _ = env.reset(seed=seed)
    positions = [observation["achieved_goal"].copy()]
    means, actions = [], []
    while True:
        # The mean action draws nothing, so the sampled actions are those of a plain rollout.
        mean, _ = policy.predict(observation, deterministic=True)
        action = mean if deterministic else policy.predict(observation, deterministic=False)[0]
        means.append(mean)
        actions.append(action)
        observation, _, terminated, truncated, info = env.step(action)
        positions.append(observation["achieved_goal"].copy())
        if terminated or truncated:
            break
    # Gymnasium-Robotics' maze envs report success as info["success"].
    success = bool(info["success"])
    second_half = np.array(positions[len(positions) // 2 :])
    path = float(np.linalg.norm(np.diff(second_half, axis=0), axis=1).sum())
    means_array, actions_array = np.array(means), np.array(actions)
    return Episode(
        success,
        bool(terminated) and not success,
        path,
        mean_rms(np.diff(means_array, axis=0)),
        mean_rms(actions_array - means_array),
    )


def mean_rms(rows: np.ndarray) -> float:
    """The mean over rows of each row's root mean square (0 for no rows)."""
    return float(np.sqrt((rows**2).mean(axis=1)).mean()) if len(rows) else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0, help="reset seeds are seed .. seed + episodes - 1")
    parser.add_argument("--still", type=float, default=0.5, help="metres: less is standing still")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be at least 1")
    config_path = args.run_dir / "config.toml"
    if not config_path.is_file():
        parser.error(f"{config_path} does not exist: pass a run directory that `dynagoal train` wrote")
    config = tomllib.loads(config_path.read_text())
    env_id = config["env_id"]
    if "Maze" not in env_id:
        parser.error(f"{env_id} is not a maze env: the achieved goal is not the agent's position")
    env_kwargs = config.get("config", {}).get("env", {})
    env = gym.make(f"dynagoal/{env_id}", **env_kwargs)
    # The sampled actions' draws come from the policy's seed, the resets from --seed.
    policy = dynagoal.load_policy(args.run_dir, seed=args.seed)
    for deterministic in (True, False):
        episodes = [
            run_episode(env, policy, args.seed + index, deterministic)
            for index in range(args.episodes)
        ]
        failures = [episode for episode in episodes if not episode.success]
        # A flipped Ant's episode ends early (terminate_when_flipped): not a stall.
        timed_out = [episode for episode in failures if not episode.terminated_without_success]
        still = sum(episode.second_half_path_m < args.still for episode in timed_out)
        print(
            f"{env_id}, {'mean' if deterministic else 'sampled'} actions: success "
            f"{1 - len(failures) / len(episodes):.3f} over {len(episodes)} episodes; median path "
            f"in the second half {np.median([e.second_half_path_m for e in episodes]):.2f} m; "
            f"failures at the time limit that moved < {args.still} m in their second half: "
            f"{still} of {len(timed_out)}; failures that ended early (flipped): "
            f"{len(failures) - len(timed_out)}; per step, the mean action moved "
            f"{np.median([e.mean_action_change for e in episodes]):.3f} and the action taken was "
            f"{np.median([e.action_from_mean for e in episodes]):.3f} from it (RMS, medians)",
            flush=True,
        )


if __name__ == "__main__":
    main()
