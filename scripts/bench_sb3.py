"""Training throughput of stable-baselines3 on a goal task: the baseline of `dynagoal bench train --sb3`.

Trains sb3's DDPG, SAC or sb3-contrib's TQC with its HER replay buffer ("future" relabelling)
on the recipe given on the command line and prints env steps per second including training, as
one JSON line. `dynagoal bench train --sb3 PYTHON` calls it with the recipe it is timing itself
(its loop of episodes and updates per cycle, networks, batch, discount, Polyak rate, learning
rate, noise, HER k), so both numbers come from one run on one machine state. The defaults are the
baselines 1-worker DDPG recipe (`--preset her_1_worker`).

The clock starts after `--warmup` env steps (the buffer past learning_starts, every lazy
initialisation done) and stops after `--steps` more. Only throughput is measured; the runs are
far too short to learn. Needs the PyTorch venv: "$(scripts/torch_reference_venv.sh)".
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DDPG, SAC, HerReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise

# Registers the envs, with the mujoco enum workaround (see reference_env.py).
import reference_env  # noqa: F401


class ScaledActions(gym.ActionWrapper):
    """dynagoal's `max_action` below the env's range: the policy acts in [-1, 1] and the env
    gets `scale` times that, as dynagoal's actor outputs `max_action * tanh(.)`."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        super().__init__(env)
        self.scale = scale

    def action(self, action: np.ndarray) -> np.ndarray:
        return self.scale * action


class EndWhenFlipped(gym.Wrapper):
    """dynagoal's `terminate_when_flipped` for AntMaze (not a Gymnasium option): the episode
    terminates once the torso's z axis points down, 1 - 2 (qx^2 + qy^2) < 0 for its quaternion
    (w, x, y, z) = qpos[3:7], as crates/envs/src/ant_maze.rs defines it."""

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        qpos = self.env.unwrapped.ant_env.data.qpos
        flipped = 1.0 - 2.0 * (qpos[4] ** 2 + qpos[5] ** 2) < 0.0
        return observation, reward, terminated or flipped, truncated, info

def model_for(args, env):
    """The recipe `dynagoal bench train --sb3` passes: its own loop (episodes per cycle, updates
    per cycle), networks, batch, discount, Polyak rate, learning rate, noise and HER k."""
    common = dict(
        learning_rate=args.learning_rate,
        buffer_size=1_000_000,
        learning_starts=100,
        batch_size=args.batch_size,
        tau=args.tau,
        gamma=args.gamma,
        # dynagoal's update_count: a fixed count per cycle of episodes, or per env step.
        train_freq=(args.cycle_steps, "step")
        if args.cycle_steps > 0
        else (args.episodes_per_cycle, "episode"),
        gradient_steps=args.updates_per_cycle,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=args.her_k, goal_selection_strategy="future"),
        device="cpu",
    )
    if args.algo == "ddpg":
        actions = env.action_space.shape[0]
        noise = NormalActionNoise(np.zeros(actions), args.noise * np.ones(actions))
        return DDPG(
            "MultiInputPolicy",
            env,
            action_noise=noise,
            policy_kwargs=dict(net_arch=args.hidden),
            **common,
        )
    policy_kwargs = dict(net_arch=args.hidden, n_critics=args.critics)
    if args.algo == "sac":
        return SAC("MultiInputPolicy", env, policy_kwargs=policy_kwargs, **common)
    from sb3_contrib import TQC

    return TQC("MultiInputPolicy", env, policy_kwargs=policy_kwargs, **common)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algo", choices=["ddpg", "sac", "tqc"], default="ddpg")
    parser.add_argument("--env", default="FetchPush-v4")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="gym.make kwargs, JSON")
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps")
    parser.add_argument("--warmup", type=int, default=500, help="untimed env steps first")
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    parser.add_argument("--seed", type=int, default=0)
    # The recipe; the defaults are the baselines 1-worker DDPG recipe (--preset her_1_worker).
    hidden = lambda text: [int(width) for width in text.split(",")]  # noqa: E731
    parser.add_argument("--hidden", type=hidden, default=[256, 256, 256])
    parser.add_argument("--critics", type=int, default=2, help="SAC/TQC critics")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--gamma", type=float, default=0.98)
    parser.add_argument("--tau", type=float, default=0.05)
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    parser.add_argument("--noise", type=float, default=0.2, help="DDPG Gaussian action noise")
    parser.add_argument("--her-k", type=int, default=4)
    parser.add_argument("--episodes-per-cycle", type=int, default=2)
    parser.add_argument("--updates-per-cycle", type=int, default=40)
    parser.add_argument(
        "--cycle-steps",
        type=int,
        default=0,
        help="if > 0, update after every this many env steps instead of every "
        "--episodes-per-cycle episodes (dynagoal's update_count = per_env_step)",
    )
    parser.add_argument(
        "--action-scale", type=float, default=1.0, help="dynagoal's max_action"
    )
    parser.add_argument(
        "--terminate-when-flipped",
        action="store_true",
        help="dynagoal's AntMaze extension, as a wrapper",
    )
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    env = gym.make(args.env, **args.env_kwargs)
    if args.terminate_when_flipped:
        env = EndWhenFlipped(env)
    if args.action_scale != 1.0:
        env = ScaledActions(env, args.action_scale)
    model = model_for(args, env)
    model.set_random_seed(args.seed)
    model.learn(total_timesteps=args.warmup)
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps, reset_num_timesteps=False)
    seconds = time.perf_counter() - start
    print(
        json.dumps(
            {
                "library": "stable-baselines3",
                "algo": args.algo,
                "env": args.env,
                "threads": args.threads,
                "recipe": {
                    key: getattr(args, key)
                    for key in [
                        "hidden", "critics", "batch_size", "gamma", "tau", "learning_rate",
                        "noise", "her_k", "episodes_per_cycle", "updates_per_cycle",
                        "cycle_steps", "action_scale", "terminate_when_flipped",
                    ]
                },
                "timed_env_steps": args.steps,
                "seconds": round(seconds, 3),
                "env_steps_per_s": round(args.steps / seconds, 2),
                "torch": torch.__version__,
            }
        )
    )


if __name__ == "__main__":
    main()
