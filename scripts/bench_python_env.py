#!/usr/bin/env python3
"""Steps/s of the real Python Gymnasium-Robotics env, as the baseline for the Rust port.

    "$(scripts/reference_venv.sh)" scripts/bench_python_env.py [ENV_ID=FetchPush-v4] [N=2000] [KWARGS_JSON={}]

gym.make(ENV_ID, **KWARGS); reset(seed=0); 100 warm-up steps; then 3 timed runs of N env.step calls each
(through the usual TimeLimit/OrderEnforcing/PassiveEnvChecker wrappers), with random float32
actions in [-1, 1] (of the env's action shape) from np.random.default_rng(0), resetting whenever an
episode is truncated or terminated (resets are inside the timed region). Prints one line of JSON to stdout:
    {"env_id": ..., "steps_per_s_median": ..., "runs": [...]}
"""

import json
import statistics
import sys
import time

import numpy as np

import gymnasium as gym

# Registers the envs, with the mujoco enum workaround (see reference_env.py).
import reference_env  # noqa: E402,F401

WARMUP = 100
REPEATS = 3


def run_steps(env, rng, n):
    for _ in range(n):
        action = rng.uniform(-1.0, 1.0, size=env.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()


def main(argv):
    env_id = argv[1] if len(argv) > 1 else "FetchPush-v4"
    n = int(argv[2]) if len(argv) > 2 else 2000
    kwargs = json.loads(argv[3]) if len(argv) > 3 else {}
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    run_steps(env, rng, WARMUP)
    runs = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        run_steps(env, rng, n)
        runs.append(n / (time.perf_counter() - t0))
    env.close()
    print(
        json.dumps(
            {
                "env_id": env_id,
                "steps_per_s_median": statistics.median(runs),
                "runs": runs,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv)
