"""The trainer from Python: ``dynagoal.train`` makes the CLI's run (same config, metrics and
files), resumes, stops on Ctrl-C with a checkpoint; ``load_policy`` reproduces ``dynagoal
eval``; a pure-Python GoalEnv trains to success through the Rust trainer with every goal
source; bad input is a Python exception naming it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import point_env
import pytest

import dynagoal
from dynagoal import _dynagoal

ROOT = Path(__file__).resolve().parents[3]
BINARY = ROOT / "target" / "release" / "dynagoal"
#: A short PointReach run: seconds.
SHORT = {"schedule.cycles_per_epoch": 3, "schedule.eval_episodes": 5}
#: metrics.csv columns that time the run, and so differ between two runs of it.
TIMING = {"wall_time_s", "env_steps_per_s", "collect_time_s", "update_time_s", "evaluate_time_s"}

needs_binary = pytest.mark.skipif(
    not BINARY.is_file(), reason="the dynagoal binary is not built (cargo build --release)"
)


def timeless(run: dynagoal.Run) -> dict[str, list[str]]:
    """The metrics apart from timing, as text (so that NaN equals NaN)."""
    return {
        name: [repr(value) for value in values.tolist()]
        for name, values in run.metrics.items()
        if name not in TIMING
    }


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(BINARY), *args], capture_output=True, text=True, timeout=300, check=True
    )


@needs_binary
def test_a_run_from_python_is_the_clis_run(tmp_path):
    overrides = {"schedule.cycles_per_epoch": 3, "agent.batch_size": 64}
    run = dynagoal.train(
        env="PointReach-v0", epochs=2, seed=3, set=overrides, run_dir=tmp_path / "py", quiet=True
    )
    sets = [arg for key, value in overrides.items() for arg in ("--set", f"{key}={value}")]
    cli("train", "--env", "PointReach-v0", "--epochs", "2", "--seed", "3", *sets,
        "--run-dir", str(tmp_path / "cli"), "--quiet")
    other = dynagoal.Run.load(tmp_path / "cli")
    assert run.config_toml == other.config_toml
    assert timeless(run) == timeless(other)
    files = {path.name.split(".")[0] for path in run.run_dir.iterdir()}
    assert files == {path.name.split(".")[0] for path in other.run_dir.iterdir()}
    assert {"config", "metrics", "policy", "checkpoint", "summary", "events"} <= files
    assert set(run.summary) == {"epochs", "env_steps", "final_test_success", "wall_time_s"}
    assert run.summary["epochs"] == 2 and run.metrics["epoch"].tolist() == [0, 1]
    assert run.metrics["test_success"].dtype == np.float64
    assert run.summary["final_test_success"] == run.metrics["test_success"][-1]


def test_a_resumed_run_extended_equals_a_longer_one(tmp_path):
    short = dynagoal.train(
        env="PointReach-v0", epochs=2, set=SHORT, run_dir=tmp_path / "a", quiet=True
    )
    extended = dynagoal.train(resume=short.run_dir, epochs=3, quiet=True)
    longer = dynagoal.train(
        env="PointReach-v0", epochs=3, set=SHORT, run_dir=tmp_path / "b", quiet=True
    )
    assert timeless(extended) == timeless(longer)
    with pytest.raises(ValueError, match="would change the results"):
        dynagoal.train(resume=short.run_dir, set={"agent.batch_size": 3}, quiet=True)
    with pytest.raises(ValueError, match="goals cannot be given"):
        dynagoal.train(resume=short.run_dir, goals="ddf")
    with pytest.raises(FileExistsError, match=r"dynagoal.train\(resume="):
        dynagoal.train(env="PointReach-v0", run_dir=short.run_dir, quiet=True)
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        dynagoal.train(resume=tmp_path / "nothing")


def test_ctrl_c_writes_a_checkpoint_and_raises_keyboard_interrupt(tmp_path):
    run_dir = tmp_path / "run"
    script = textwrap.dedent(
        f"""
        import signal
        import dynagoal
        # A shell that starts the tests in the background (`cmd &`) hands its children SIGINT
        # ignored, and Python then installs no KeyboardInterrupt handler; a terminal's Ctrl-C
        # reaches a process with the default one, which this restores.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            dynagoal.train(env="PointReach-v0", epochs=100000, run_dir={str(run_dir)!r},
                           quiet=True, set={{"schedule.cycles_per_epoch": 2}})
        except KeyboardInterrupt as interrupt:
            print("KeyboardInterrupt:", interrupt)
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    metrics = run_dir / "metrics.csv"
    deadline = time.monotonic() + 60
    while not (metrics.is_file() and len(metrics.read_text().splitlines()) >= 3):
        assert time.monotonic() < deadline and child.poll() is None, child.communicate()
        time.sleep(0.05)
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=60)
    assert child.returncode == 0, err
    assert "KeyboardInterrupt: interrupted at epoch" in out and "checkpoint written" in out, out
    assert "dynagoal.train(resume=" in out
    reached = len(metrics.read_text().splitlines()) - 1
    resumed = dynagoal.train(resume=run_dir, epochs=reached + 1, quiet=True)
    assert resumed.summary["epochs"] == reached + 1


def python_success(policy: dynagoal.Policy, env_id: str, episodes: int, seed: int) -> float:
    """``dynagoal eval``'s episodes (its reset seeds, its success at the last step), run in
    Python with ``load_policy`` on the Gymnasium env."""
    env = gym.make(f"dynagoal/{env_id}")
    successes = 0
    for reset_seed in _dynagoal.evaluation_reset_seeds(seed, episodes):
        observation, _ = env.reset(seed=reset_seed)
        while True:
            action, state = policy.predict(observation, deterministic=True)
            assert state is None and action.shape == (2,) and action.dtype == np.float32
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                successes += bool(info["is_success"])
                break
    return successes / episodes


@needs_binary
def test_load_policy_reproduces_dynagoal_eval(tmp_path):
    run = dynagoal.train(env="PointReach-v0", epochs=3, run_dir=tmp_path / "run", quiet=True)
    report = json.loads(cli("eval", str(run.run_dir), "--episodes", "40", "--seed", "7",
                            "--json").stdout)
    policy = dynagoal.load_policy(run.run_dir)
    assert policy.env_id == "PointReach-v0"
    assert python_success(policy, "PointReach-v0", 40, 7) == report["success_rate"]
    # A policy file loads on its own; batched observations give rows of the same actions.
    same = dynagoal.load_policy(run.run_dir / "policy.safetensors")
    rows = {"observation": np.random.default_rng(0).uniform(-1, 1, (5, 2)),
            "achieved_goal": np.zeros((5, 2)), "desired_goal": np.ones((5, 2))}
    batch, _ = same.predict(rows)
    assert batch.shape == (5, 2)
    single, _ = policy.predict({key: value[3] for key, value in rows.items()})
    np.testing.assert_array_equal(single, batch[3])


def test_a_policy_trained_on_the_achieved_goal_reads_it_in_predict_and_eval(tmp_path):
    run = dynagoal.train(env="PointReach-v0", epochs=1, run_dir=tmp_path / "run", quiet=True,
                         set={**SHORT, "agent.policy_input": "observation_achieved_desired_goal"})
    assert 'policy_input = "observation_achieved_desired_goal"' in run.config_toml
    policy = dynagoal.load_policy(run.run_dir)
    assert policy.reads_achieved_goal
    report = json.loads(cli("eval", str(run.run_dir), "--episodes", "20", "--seed", "3",
                            "--json").stdout)
    assert python_success(policy, "PointReach-v0", 20, 3) == report["success_rate"]
    here = {"observation": np.zeros(2), "achieved_goal": np.zeros(2), "desired_goal": np.ones(2)}
    elsewhere = {**here, "achieved_goal": np.full(2, -0.8)}
    assert not np.array_equal(policy.predict(here)[0], policy.predict(elsewhere)[0])
    with pytest.raises(TypeError, match="reads 'achieved_goal'"):
        policy.predict({"observation": np.zeros(2), "desired_goal": np.ones(2)})
    with pytest.raises(ValueError, match="not the same batch"):
        policy.predict({**here, "achieved_goal": np.zeros((3, 2))})


def test_predict_rejects_observations_of_the_wrong_shape_or_dtype(tmp_path):
    run = dynagoal.train(env="PointReach-v0", epochs=1, set=SHORT, run_dir=tmp_path / "r",
                         quiet=True)
    policy = run.policy()
    good = {"observation": np.zeros(2), "achieved_goal": np.zeros(2), "desired_goal": np.zeros(2)}
    with pytest.raises(ValueError, match=r"shape \(3,\).*takes \(2,\) or \(n, 2\)"):
        policy.predict({**good, "observation": np.zeros(3)})
    with pytest.raises(ValueError, match="not the same batch"):
        policy.predict({**good, "observation": np.zeros((4, 2))})
    with pytest.raises(TypeError, match="dtype"):
        policy.predict({**good, "desired_goal": np.array(["a", "b"])})
    with pytest.raises(TypeError, match="goal-dict observation"):
        policy.predict(np.zeros(6))
    with pytest.raises(OSError, match="not a run directory|cannot read"):
        dynagoal.load_policy(tmp_path / "missing.safetensors")


def test_a_pure_python_goal_env_trains_to_success(tmp_path):
    run_dir = tmp_path / "run"
    run = dynagoal.train(env=point_env.make, preset="point_reach", seed=0, run_dir=run_dir,
                         set={"schedule.eval_episodes": 50}, quiet=True)
    assert run.summary["final_test_success"] >= 0.9, run.metrics["test_success"]
    assert "env_id = \"python/PointReachPy-v0\"" in run.config_toml
    policy = dynagoal.load_policy(run_dir)
    assert policy.env_id == "python/PointReachPy-v0"


@pytest.mark.parametrize("goals", ["ddf", "mega", "omega"])
def test_every_goal_source_trains_a_python_env(tmp_path, goals):
    run = dynagoal.train(env=point_env.make, goals=goals, preset="point_reach", epochs=1,
                         set={**SHORT, "ddf.retrain_every": 40}, run_dir=tmp_path / goals,
                         quiet=True)
    assert len(run.metrics["epoch"]) == 1 and "goals_proposed_fraction" in run.metrics


def test_a_declared_reward_form_is_checked_against_compute_reward(tmp_path):
    declared = dynagoal.RewardForm("sparse_negative", point_env.THRESHOLD)
    run = dynagoal.train(env=point_env.make, reward=declared, epochs=1, set=SHORT,
                         preset="point_reach", run_dir=tmp_path / "good", quiet=True)
    assert run.summary["epochs"] == 1
    wrong = dynagoal.RewardForm("sparse_zero_one", point_env.THRESHOLD)
    with pytest.raises(RuntimeError, match="disagrees with the env's compute_reward"):
        dynagoal.train(env=point_env.make, reward=wrong, epochs=1, set=SHORT,
                       preset="point_reach", run_dir=tmp_path / "wrong", quiet=True)
    with pytest.raises(ValueError, match="unknown reward shape"):
        dynagoal.RewardForm("sparse", 0.1)


class FlakyEnv(point_env.PointReachEnv):
    """Raises from step once `fail_after` steps (over all instances) have run."""

    steps = 0
    fail_after: int | None = None

    def step(self, action):
        FlakyEnv.steps += 1
        if FlakyEnv.fail_after is not None and FlakyEnv.steps > FlakyEnv.fail_after:
            raise ValueError("the simulator broke")
        return super().step(action)


def test_an_env_whose_step_raises_keeps_its_checkpoint_and_resumes(tmp_path):
    def make():
        return gym.wrappers.TimeLimit(FlakyEnv(), max_episode_steps=20)

    # One epoch: 3 cycles of 2 episodes of 20 steps, and 5 evaluation episodes: 220 steps.
    FlakyEnv.steps, FlakyEnv.fail_after = 0, 400
    run_dir = tmp_path / "run"
    with pytest.raises(RuntimeError, match="step raised ValueError: the simulator broke") as info:
        dynagoal.train(env=make, epochs=3, set=SHORT, preset="point_reach", run_dir=run_dir,
                       quiet=True)
    assert isinstance(info.value.__cause__, ValueError)
    assert "keeps its last checkpoint" in str(info.value)
    assert (run_dir / "checkpoint.safetensors").is_file()
    FlakyEnv.fail_after = None
    with pytest.raises(ValueError, match="give the same env again"):
        dynagoal.train(resume=run_dir, quiet=True)
    resumed = dynagoal.train(resume=run_dir, env=make, quiet=True)
    assert resumed.metrics["epoch"].tolist() == [0, 1, 2]


def test_bad_envs_and_names_are_python_exceptions(tmp_path):
    class NotGoal(point_env.PointReachEnv):
        def __init__(self):
            super().__init__()
            self.observation_space = gym.spaces.Box(-1, 1, (6,))

    class WrongShape(point_env.PointReachEnv):
        def compute_reward(self, achieved_goal, desired_goal, info):
            # Right for one pair, a column for a batch.
            rewards = super().compute_reward(achieved_goal, desired_goal, info)
            return rewards[:, None] if np.ndim(rewards) else rewards

    class Discrete(point_env.PointReachEnv):
        def __init__(self):
            super().__init__()
            self.action_space = gym.spaces.Discrete(4)

    def limited(cls):
        return lambda: gym.wrappers.TimeLimit(cls(), max_episode_steps=20)

    run_dir = tmp_path / "never"
    with pytest.raises(TypeError, match="is not a GoalEnv.*Dict with the keys"):
        dynagoal.train(env=limited(NotGoal), run_dir=run_dir)
    with pytest.raises(ValueError, match=r"compute_reward returned shape \(2, 1\).*shape \(2,\)"):
        dynagoal.train(env=limited(WrongShape), run_dir=run_dir)
    with pytest.raises(TypeError, match="action_space must be a 1-D Box of floats"):
        dynagoal.train(env=limited(Discrete), run_dir=run_dir)
    with pytest.raises(ValueError, match="has no time limit"):
        dynagoal.train(env=point_env.PointReachEnv, run_dir=run_dir)
    with pytest.raises(TypeError, match="a callable returning"):
        dynagoal.train(env=point_env.make(), run_dir=run_dir)
    with pytest.raises(TypeError, match="dynagoal's own env: pass its id, env='PointReach-v0'"):
        dynagoal.train(env=lambda: gym.make("dynagoal/PointReach-v0"), run_dir=run_dir)
    with pytest.raises(ValueError, match='did you mean "FetchPush-v4"'):
        dynagoal.train(env="FetchPush-v5", run_dir=run_dir)
    with pytest.raises(ValueError, match='unknown goal source "omegaa"; goal sources: env, ddf'):
        dynagoal.train(env="PointReach-v0", goals="omegaa", run_dir=run_dir)
    with pytest.raises(ValueError, match='unknown algorithm "ppo"; algorithms: ddpg, sac, tqc'):
        dynagoal.train(env="PointReach-v0", algo="ppo", run_dir=run_dir)
    with pytest.raises(ValueError, match="unknown preset"):
        dynagoal.train(env="PointReach-v0", preset="her_20_workers", run_dir=run_dir)
    with pytest.raises(ValueError, match="batch_sise.*batch_size"):
        dynagoal.train(env="PointReach-v0", set={"agent.batch_sise": 3}, run_dir=run_dir)
    assert not run_dir.exists(), "bad input leaves no run directory"
