"""The single envs through Gymnasium: registration, Gymnasium's check_env on every id (rgb_array
included), spaces and infos beside Gymnasium-Robotics', batched goal functions, parity with the
Rust env and the Python originals, and bad input as exceptions."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dynagoal

ROOT = Path(__file__).resolve().parents[3]
IDS = dynagoal.registered_ids()


def can_render() -> bool:
    try:
        env = gym.make("dynagoal/FetchReach-v4", render_mode="rgb_array", width=32, height=32)
        env.reset(seed=0)
        env.render()
        env.close()
        return True
    except RuntimeError:
        return False


RENDERS = can_render()


def test_every_registered_id_is_a_gymnasium_env():
    assert len(IDS) > 50 and "FetchPush-v4" in IDS and "PointMaze_UMaze-v3" in IDS
    gym.register_envs(dynagoal)
    for env_id in IDS:
        assert f"dynagoal/{env_id}" in gym.registry, env_id


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    renderable = env_id != "PointReach-v0" and RENDERS
    kwargs = {"render_mode": "rgb_array", "width": 64, "height": 64} if renderable else {}
    env = gym.make(f"dynagoal/{env_id}", **kwargs)
    # check_env remakes the env from its spec for each render mode, so rendering is checked too.
    check_env(env.unwrapped, skip_render_check=not renderable)
    if renderable:
        env.reset(seed=1)
        frame = env.render()
        assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


def test_time_limit_and_kwargs_follow_gymnasium():
    env = gym.make("dynagoal/FetchReach-v4")
    assert env.spec.max_episode_steps == 50
    env.reset(seed=0)
    truncated = [env.step(env.action_space.sample())[3] for _ in range(50)]
    assert truncated == [False] * 49 + [True]
    short = gym.make("dynagoal/PointMaze_UMaze-v3", max_episode_steps=3, continuing_task=False)
    short.reset(seed=0)
    assert [short.step(np.zeros(2))[3] for _ in range(3)] == [False, False, True]
    dense = gym.make("dynagoal/FetchPush-v4", reward_type="dense")
    dense.reset(seed=0)
    assert dense.step(np.zeros(4))[1] < 0 and dense.unwrapped.dynagoal_spec["reward_shape"] == (
        "dense_negative_distance"
    )


def test_batched_goal_functions_match_the_steps():
    for env_id in ["FetchPush-v4", "FetchPushDense-v4", "PointMaze_UMaze-v3", "AntMaze_UMaze-v5"]:
        env = gym.make(f"dynagoal/{env_id}", continuing_task=False) if "Maze" in env_id else (
            gym.make(f"dynagoal/{env_id}")
        )
        obs, _ = env.reset(seed=3)
        achieved, desired, rewards, terminated = [], [], [], []
        # Start on the goal, so both reward values occur.
        obs = env.unwrapped.set_goal(obs["achieved_goal"] + 0.01)
        for _ in range(10):
            obs, reward, term, _, info = env.step(env.action_space.sample())
            achieved.append(obs["achieved_goal"])
            desired.append(obs["desired_goal"])
            rewards.append(reward)
            terminated.append(term)
            single = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
            assert np.ndim(single) == 0 and single == reward
            if term:
                break
        a, d = np.array(achieved), np.array(desired)
        u = env.unwrapped
        np.testing.assert_array_equal(u.compute_reward(a, d, {}), rewards)
        np.testing.assert_array_equal(u.compute_terminated(a, d, {}), terminated)
        assert u.compute_truncated(a, d, {}).shape == (len(a),)
        # SB3's HER call: a batch of shape (n, goal_dim), and leading dims broadcast.
        assert u.compute_reward(a[None], d[None], {}).shape == (1, len(a))
        assert u.compute_reward(a, d[0], {}).shape == (len(a),)


def test_infos_and_spaces_are_gymnasium_robotics():
    fetch = gym.make("dynagoal/FetchPush-v4")
    _, info = fetch.reset(seed=0)
    assert info == {}
    info = fetch.step(np.zeros(4, dtype=np.float32))[4]
    assert set(info) == {"is_success"} and isinstance(info["is_success"], np.float32)
    maze = gym.make("dynagoal/AntMaze_UMaze-v5")
    _, info = maze.reset(seed=0)
    assert set(info) == {"success"} and isinstance(info["success"], bool)
    assert isinstance(maze.step(np.zeros(8))[4]["success"], bool)




def original(env_id):
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(gymnasium_robotics)
    return gym.make(env_id)


@pytest.mark.parametrize(
    "env_id", ["FetchPush-v4", "FetchReach-v4", "PointMaze_Medium-v3", "AntMaze_UMaze-v5"]
)
def test_parity_with_gymnasium_robotics(env_id):
    """Same seed, same actions: Gymnasium-Robotics' observations (mazes bit for bit; Fetch to
    the last bits, README "Faithfulness"), spaces and rewards."""
    ours, theirs = gym.make(f"dynagoal/{env_id}"), original(env_id)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    tolerance = 0.0 if "Maze" in env_id else 1e-12
    rng = np.random.default_rng(0)
    for seed in [0, 7]:
        a, _ = ours.reset(seed=seed)
        b, _ = theirs.reset(seed=seed)
        for t in range(40):
            for key in a:
                np.testing.assert_allclose(a[key], b[key], rtol=0, atol=tolerance, err_msg=f"{key} t={t}")
            action = rng.uniform(-1, 1, ours.action_space.shape).astype(np.float32)
            a, ra, ta, _, ia = ours.step(action)
            b, rb, tb, _, ib = theirs.step(action)
            assert (ra, ta) == (float(rb), bool(tb)) and set(ia) <= set(ib)


def rust_rollout(env_id, seed, actions):
    """The Rust env's own rollout (`dynagoal env rollout`), floats printed round-trip exact."""
    binary = Path(os.environ.get("DYNAGOAL_BIN", ROOT / "target" / "release" / "dynagoal"))
    if not binary.is_file():
        pytest.skip(f"{binary} is not built (cargo build --release; ./dynagoal test builds it)")
    text = "\n".join(" ".join(repr(float(v)) for v in a) for a in actions)
    out = subprocess.run(
        [str(binary), "env", "rollout", "--env", env_id, "--seed", str(seed), "--actions", "-"],
        input=text, capture_output=True, text=True, check=True, cwd=ROOT,
    ).stdout
    return [json.loads(line) for line in out.splitlines()]


@pytest.mark.parametrize("env_id", ["FetchPickAndPlace-v4", "PointMaze_UMaze-v3", "AntMaze_Open-v4"])
def test_golden_parity_with_the_rust_env(env_id):
    env = gym.make(f"dynagoal/{env_id}")
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (30, *env.action_space.shape)).astype(np.float32)
    lines = rust_rollout(env_id, 4, actions)
    obs, _ = env.reset(seed=4)
    for t, line in enumerate(lines):
        for key in obs:
            assert obs[key].tolist() == line[key], f"{env_id} step {t} {key}"
        if t < len(actions):
            obs, reward, _, _, _ = env.step(actions[t])
            assert reward == lines[t + 1]["reward"]


def test_bad_input_is_a_python_exception():
    env = gym.make("dynagoal/FetchPush-v4").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4,\).*got shape \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(TypeError, match="dtype <U1"):
        env.step(np.array(["a", "b", "c", "d"]))
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([0, np.nan, 0, 0]))
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"goal_cell": [1, 1]})
    with pytest.raises(ValueError, match="goal has 2 values"):
        env.reset(options={"goal": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        env.compute_reward(np.zeros((5, 2)), np.zeros((5, 2)), {})
    with pytest.raises(ValueError, match='did you mean "FetchPush-v4"'):
        dynagoal.DynagoalGoalEnv("FetchPush-v5")
    with pytest.raises(gym.error.NameNotFound):
        gym.make("dynagoal/FetchPsh-v4")
    with pytest.raises(ValueError, match="maze_map does not apply"):
        gym.make("dynagoal/FetchPush-v4", maze_map=[[1]])
    with pytest.raises(ValueError, match="maze_mpa"):
        gym.make("dynagoal/PointMaze_UMaze-v3", maze_mpa=[[1]])
    with pytest.raises(ValueError, match="call reset before step"):
        dynagoal.DynagoalGoalEnv("FetchReach-v4").step(np.zeros(4))
    with pytest.raises(ValueError, match="renders in modes"):
        dynagoal.DynagoalGoalEnv("FetchReach-v4", render_mode="human")
