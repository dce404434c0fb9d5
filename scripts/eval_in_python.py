"""Runs a dynagoal policy in the original Python environment (gymnasium-robotics) with NumPy only.

    .venv-reference/bin/python scripts/eval_in_python.py RUN_DIR [--episodes 100] [--seed 0]

(the venv comes from scripts/reference_venv.sh). It reads RUN_DIR/policy.safetensors and
RUN_DIR/config.toml, rebuilds the deterministic policy exactly as dynagoal evaluates it, and
prints the success rate (`is_success` at the last step) on the env's own goals, with the run's
env kwargs (`[config.env]`, e.g. a custom `maze_map`). Two uses: a
cross-check that a policy trained on the Rust port works on the reference env, and the
reference for anyone loading a dynagoal policy in Python (docs/policy-format.md).
"""

import argparse
import json
import pathlib
import struct
import tomllib

import numpy as np

# The normaliser's constants (crates/learn/src/normalizer.rs, from baselines her/).
STD_EPSILON = 0.01
CLIP_OBSERVATION = 200.0
CLIP_RANGE = 5.0


def read_safetensors(path):
    """Tensors by name and the string metadata of a safetensors file."""
    data = pathlib.Path(path).read_bytes()
    (header_length,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + header_length])
    metadata = header.pop("__metadata__", {})
    body = data[8 + header_length :]
    dtypes = {"F32": np.float32, "F64": np.float64}
    tensors = {}
    for name, entry in header.items():
        start, end = entry["data_offsets"]
        tensors[name] = np.frombuffer(body[start:end], dtype=dtypes[entry["dtype"]]).reshape(
            entry["shape"]
        )
    return tensors, metadata


class Policy:
    """max_action * tanh(MLP([normalised observation, normalised goal])) for DDPG's
    `deterministic` head; for SAC's and TQC's `squashed_gaussian` head the MLP outputs
    [mean, log_std] and the deterministic action is max_action * tanh(mean)."""

    def __init__(self, path):
        tensors, meta = read_safetensors(path)
        if meta.get("format") != "dynagoal-policy" or meta.get("format_version") not in ("1", "2"):
            raise SystemExit(f"{path}: not a version-1 or -2 dynagoal policy")
        self.env_id = meta["env_id"]
        self.max_action = np.float32(float(meta["max_action"]))
        # Policies from before SAC carry no head: DDPG's.
        self.head = meta.get("actor_head", "deterministic")
        if self.head not in ("deterministic", "squashed_gaussian"):
            raise SystemExit(f"{path}: unknown actor_head {self.head!r}")
        layers = json.loads(meta["actor_layers"])
        flat = tensors["actor"].ravel()
        # Per layer: the weight matrix (inputs x units, row-major), then the bias.
        self.layers = []
        offset = 0
        for inputs, units in zip(layers[:-1], layers[1:]):
            weight = flat[offset : offset + inputs * units].reshape(inputs, units)
            offset += inputs * units
            bias = flat[offset : offset + units]
            offset += units
            self.layers.append((weight, bias))
        if offset != flat.size:
            raise SystemExit(f"{path}: actor has {flat.size} parameters, layers need {offset}")
        self.observation = self._statistics(tensors, meta, "observation")
        self.goal = self._statistics(tensors, meta, "goal")

    @staticmethod
    def _statistics(tensors, meta, prefix):
        count = float(meta[f"{prefix}_count"])
        mean = tensors[f"{prefix}_sum"] / count
        variance = np.maximum(tensors[f"{prefix}_sum_squares"] / count - mean * mean, STD_EPSILON**2)
        return mean.astype(np.float32), np.sqrt(variance).astype(np.float32)

    @staticmethod
    def _normalise(values, statistics):
        mean, std = statistics
        clipped = np.clip(np.asarray(values, dtype=np.float32), -CLIP_OBSERVATION, CLIP_OBSERVATION)
        return np.clip((clipped - mean) / std, -CLIP_RANGE, CLIP_RANGE)

    def act(self, observation, desired_goal):
        x = np.concatenate(
            [self._normalise(observation, self.observation), self._normalise(desired_goal, self.goal)]
        )
        for index, (weight, bias) in enumerate(self.layers):
            x = x @ weight + bias
            if index < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        if self.head == "squashed_gaussian":
            x = x[: x.size // 2]
        return self.max_action * np.tanh(x)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import gymnasium as gym

    import reference_env  # noqa: F401  (registers the envs, with its mujoco workaround)

    policy = Policy(args.run_dir / "policy.safetensors")
    config = tomllib.loads((args.run_dir / "config.toml").read_text())
    if config["env_id"] != policy.env_id:
        raise SystemExit(f"policy is for {policy.env_id}, config.toml for {config['env_id']}")
    # The run's env kwargs (its [config.env] table: maze_map, max_episode_steps, ...), so the Python
    # env is the one the policy was trained on.
    kwargs = config.get("config", {}).get("env", {})
    env = gym.make(policy.env_id, **kwargs)
    successes = 0
    for episode in range(args.episodes):
        observation, info = env.reset(seed=args.seed + episode)
        terminated = truncated = False
        while not (terminated or truncated):
            action = policy.act(observation["observation"], observation["desired_goal"])
            observation, _, terminated, truncated, info = env.step(action)
        # Fetch reports `is_success`, the mazes `success`.
        successes += bool(info["is_success"] if "is_success" in info else info["success"])
    print(
        f"{policy.env_id} (Python, gymnasium-robotics): success rate "
        f"{successes / args.episodes:.3f} over {args.episodes} episodes"
    )


if __name__ == "__main__":
    main()
