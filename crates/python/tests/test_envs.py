"""The single envs through Gymnasium: registration, Gymnasium's check_env on every id (rgb_array
included), spaces and infos beside Gymnasium-Robotics', batched goal functions, parity with the
Rust env and the Python originals, and bad input as exceptions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dynagoal
from rendering import can_render

ROOT = Path(__file__).resolve().parents[3]
IDS = dynagoal.registered_ids()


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
    flips = gym.make("dynagoal/AntMaze_UMaze-v5", terminate_when_flipped=True)
    assert flips.unwrapped.dynagoal_spec["can_terminate_without_success"]
    assert not gym.make("dynagoal/AntMaze_UMaze-v5").unwrapped.dynagoal_spec[
        "can_terminate_without_success"
    ]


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




def gymnasium_robotics_env(env_id):
    """The Python original, with the reference venv's mujoco enum workaround applied."""
    pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics is not installed")
    sys.path.insert(0, str(ROOT / "scripts"))
    import reference_env  # noqa: F401  (registers gymnasium-robotics' envs, with the shim)

    return gym.make(env_id)


@pytest.mark.parametrize("env_id", ["FetchPush-v4", "FetchReach-v4", "PointMaze_Medium-v3", "AntMaze_UMaze-v5"])
def test_spaces_and_info_keys_are_gymnasium_robotics(env_id):
    ours, theirs = gym.make(f"dynagoal/{env_id}"), gymnasium_robotics_env(env_id)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    assert ours.spec.max_episode_steps == theirs.spec.max_episode_steps
    _, ours_info = ours.reset(seed=0)
    _, theirs_info = theirs.reset(seed=0)
    assert set(ours_info) <= set(theirs_info)
    action = np.zeros(ours.action_space.shape, dtype=np.float32)
    ours_step, theirs_step = ours.step(action), theirs.step(action)
    assert set(ours_step[4]) <= set(theirs_step[4])
    for key in ours_step[4]:
        assert type(ours_step[4][key]) is type(theirs_step[4][key]), key


GOLDEN = ROOT / "crates" / "envs" / "tests" / "golden"
FIXTURES = sorted(GOLDEN.glob("Fetch*__random.json")) + sorted(GOLDEN.glob("*maze/*__random.json"))[:3]


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: p.stem)
def test_golden_trajectories_recorded_from_the_python_originals(path):
    """Trajectories recorded from gymnasium-robotics (crates/envs/tests/golden), replayed through
    the Python API with the same reset (seed, goal, start) and actions."""
    fixture = json.loads(path.read_text())
    env_id = fixture["env_id"]
    maze = "Maze" in env_id
    env = gym.make(f"dynagoal/{env_id}", **(fixture.get("env_kwargs") or {})).unwrapped
    options = {"goal": fixture["goal"]}
    start = fixture.get("start_xy") if maze else fixture.get("object_xy")
    if start is not None:
        options["initial_xy"] = start
    obs, _ = env.reset(seed=fixture["reset_seed"] if maze else 0, options=options)
    for t, want in enumerate(fixture["steps"]):
        for key in ("observation", "achieved_goal", "desired_goal"):
            np.testing.assert_allclose(
                obs[key], want[key], rtol=0, atol=1e-12, err_msg=f"{env_id} step {t} {key}"
            )
        if t < len(fixture["actions"]):
            obs, reward, terminated, _, _ = env.step(np.asarray(fixture["actions"][t], dtype=np.float32))
            assert terminated == fixture["steps"][t + 1]["terminated"]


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
    with pytest.raises(ValueError, match="terminate_when_flipped does not apply"):
        gym.make("dynagoal/PointMaze_UMaze-v3", terminate_when_flipped=True)
    with pytest.raises(ValueError, match="call reset before step"):
        dynagoal.DynagoalGoalEnv("FetchReach-v4").step(np.zeros(4))
    with pytest.raises(ValueError, match="renders in modes"):
        dynagoal.DynagoalGoalEnv("FetchReach-v4", render_mode="human")
