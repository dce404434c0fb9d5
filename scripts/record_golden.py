#!/usr/bin/env python3
"""Records golden trajectories of the real Gymnasium-Robotics Fetch and AntMaze envs for the Rust
port's tests.

Run with the reference venv's python (see scripts/reference_venv.sh):

    "$(scripts/reference_venv.sh)" scripts/record_golden.py            # every fixture
    "$(scripts/reference_venv.sh)" scripts/record_golden.py antmaze    # only the AntMaze ones
    "$(scripts/reference_venv.sh)" scripts/record_golden.py FetchPush-v4__push   # only some

AntMaze fixtures go to crates/envs/tests/golden/antmaze/ (see record_maze below for how).

Writes one JSON file per (env, scenario) into crates/envs/tests/golden/<EnvId>__<scenario>.json
(see crates/envs/tests/golden/README.md for the format). Every fixture goes through the same path,
which the Rust side reproduces as "reset with an explicit object xy and goal":

    env = gym.make(env_id); env.reset(seed=SEED); u = env.unwrapped
    write object xy into the object0:joint qpos[0:2] (object tasks only); mj_forward
    u.goal = goal; reset observation = u._get_obs()
    then 50 env.step(action) calls through the wrapped env (TimeLimit truncates at step 50).

For "random" the override writes back exactly what the env sampled. Floats are written with
repr(float(x)), so every value round-trips exactly (actions are float32 values widened to f64).
"""

import json
import math
import os
import sys

import mujoco
import numpy as np

import gymnasium as gym

# Registers the envs, with the mujoco enum workaround (see reference_env.py).
import reference_env  # noqa: E402,F401

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT_DIR = os.path.join(ROOT, "crates", "envs", "tests", "golden")
MAZE_OUT_DIRS = [os.path.join(OUT_DIR, "antmaze"), os.path.join(OUT_DIR, "pointmaze")]
N_STEPS = 50

# One reset seed per env id (also seeds the random-action generator of the "random" scenario).
SEEDS = {
    "FetchReach-v4": 11,
    "FetchPush-v4": 12,
    "FetchPickAndPlace-v4": 13,
    "FetchSlide-v4": 14,
    "FetchPushDense-v4": 15,
}


def f32_action(a):
    a = np.asarray(np.clip(a, -1.0, 1.0), dtype=np.float32)
    assert a.shape == (4,)
    return a


def toward(target, pos, gain=10.0, limit=1.0):
    """Proportional position action (before the env's x0.05 scaling), clipped to [-limit, limit]."""
    return np.clip(gain * (np.asarray(target) - np.asarray(pos)), -limit, limit)


def unit_xy(v):
    v = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


# Observation layout (object tasks): grip_pos 0:3, object_pos 3:6, object_rel_pos 6:9,
# gripper_state 9:11, object_rot 11:14, object_velp 14:17, object_velr 17:20, grip_velp 20:23,
# gripper_vel 23:25. FetchReach: grip_pos 0:3, gripper_state 3:5, grip_velp 5:8, gripper_vel 8:10.
def grip_of(obs):
    return obs["observation"][0:3]


def obj_of(obs):
    return obs["observation"][3:6]


# --- policies: each is a callable (obs, t) -> action, with its own state ------------------------


class RandomPolicy:
    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs, t):
        return self.rng.uniform(-1.0, 1.0, size=4).astype(np.float32)


class ReachPolicy:
    """a = clip(10 * (goal - grip_pos)), gripper 0."""

    def __call__(self, obs, t):
        a = np.zeros(4)
        a[:3] = toward(obs["desired_goal"], grip_of(obs))
        return a


class PushPolicy:
    """Rise, go above a point behind the object (as seen from the goal), descend, push through it.

    Once the object is within `stop` of the goal, lift off and hold. Blocked gripper (Push): a3 is
    ignored by the env, we send 0.
    """

    def __init__(self, behind=0.055, push_gain=6.0, push_limit=0.6, through=0.06, stop=0.02):
        self.phase = 0
        self.stop = stop
        self.behind = behind
        self.push_gain = push_gain
        self.push_limit = push_limit
        self.through = through

    def __call__(self, obs, t):
        grip, obj, goal = grip_of(obs), obj_of(obs), obs["desired_goal"]
        d = unit_xy(goal - obj)
        behind = obj - d * self.behind
        a = np.zeros(4)
        if self.phase == 0:  # straight up, clear of the object
            target = np.array([grip[0], grip[1], obj[2] + 0.06])
            if abs(target[2] - grip[2]) < 0.01:
                self.phase = 1
        if self.phase == 1:  # above the point behind the object
            target = behind + np.array([0.0, 0.0, 0.06])
            if np.linalg.norm((target - grip)[:2]) < 0.01:
                self.phase = 2
        if self.phase == 2:  # descend to the object's height
            target = np.array([behind[0], behind[1], obj[2]])
            if abs(target[2] - grip[2]) < 0.01:
                self.phase = 3
                self.push_z = obj[2]  # push at this height even if the object falls
        if self.phase == 3 and np.linalg.norm(obs["achieved_goal"] - goal) < self.stop:
            self.phase = 4
        if self.phase == 4:  # at the goal: lift off the object and stay there
            a[2] = 0.5 if grip[2] < obj[2] + 0.08 else 0.0
            return a
        if self.phase == 3:  # push: aim through the object along the goal direction
            target = behind + d * (self.behind + self.through)
            target[2] = self.push_z
            a[:3] = toward(target, grip, self.push_gain, self.push_limit)
            return a
        a[:3] = toward(target, grip)
        return a


class GraspPolicy:
    """Open, go above the object, descend, close (a3 = -1), lift to the goal."""

    def __init__(self):
        self.phase = 0
        self.closing = 0

    def __call__(self, obs, t):
        grip, obj, goal = grip_of(obs), obj_of(obs), obs["desired_goal"]
        a = np.zeros(4)
        if self.phase == 0:  # open, go above the object
            target = obj + np.array([0.0, 0.0, 0.08])
            a[:3] = toward(target, grip)
            a[3] = 1.0
            if np.linalg.norm(target - grip) < 0.01:
                self.phase = 1
            return a
        if self.phase == 1:  # descend, still open
            target = obj.copy()
            a[:3] = toward(target, grip)
            a[3] = 1.0
            if np.linalg.norm(target - grip) < 0.006:
                self.phase = 2
            return a
        if self.phase == 2:  # close in place
            a[:3] = toward(obj, grip)
            a[3] = -1.0
            self.closing += 1
            if self.closing >= 4:
                self.phase = 3
            return a
        a[:3] = toward(goal, grip)  # lift to the goal, keep closing
        a[3] = -1.0
        return a


class SlidePolicy:
    """Line up behind the puck, strike it toward the goal for a few steps, then back off.

    The strike is `side` off the puck's centre line (perpendicular to the goal direction), so a
    single finger hits it: hit dead centre, the puck wedges into the gap between the two closed
    fingers and is dragged back with the gripper.
    """

    def __init__(self, strike_steps, strike_speed, side):
        self.phase = 0
        self.side = side
        self.strike_steps = strike_steps
        self.strike_speed = strike_speed
        self.struck = 0
        self.d = None
        self.retreat = None

    def __call__(self, obs, t):
        grip, obj, goal = grip_of(obs), obj_of(obs), obs["desired_goal"]
        a = np.zeros(4)
        if self.phase == 0:  # get to a point behind the puck at puck height
            d = unit_xy(goal - obj)
            side = np.array([-d[1], d[0], 0.0]) * self.side
            target = obj - d * 0.07 + side
            target[2] = obj[2]
            a[:3] = toward(target, grip)
            if np.linalg.norm(target - grip) < 0.005:
                self.phase = 1
                self.d = d
            return a
        if self.phase == 1:  # strike
            a[:3] = self.d * self.strike_speed
            a[2] = toward(obj, grip)[2]
            self.struck += 1
            if self.struck >= self.strike_steps:
                self.phase = 2
            return a
        if self.retreat is None:
            self.retreat = grip - self.d * 0.15
        a[:3] = toward(self.retreat, grip, 5.0, 0.5)  # back off and hold
        return a


# --- scenarios ----------------------------------------------------------------------------------
# Each: (env_id, scenario, choose(u, sampled_xy, sampled_goal) -> (object_xy | None, goal), policy)


def keep(u, xy, goal):
    return xy, goal


def reach_scripted(u, xy, goal):
    return None, u.initial_gripper_xpos + np.array([0.12, -0.1, 0.1])


def push_choose(u, xy, goal):
    g0 = u.initial_gripper_xpos
    obj = g0[:2] + np.array([0.05, -0.05])  # table0 spans x 1.05..1.55, y 0.40..1.10
    return obj, np.array([obj[0] + 0.02, obj[1] + 0.15, u.height_offset])


def push_off_table_choose(u, xy, goal):
    g0 = u.initial_gripper_xpos
    obj = g0[:2] + np.array([0.12, 0.02])  # table0 spans x 1.05..1.55, y 0.40..1.10
    return obj, np.array([obj[0] + 0.25, obj[1], u.height_offset])


def grasp_choose(u, xy, goal):
    g0 = u.initial_gripper_xpos
    obj = g0[:2] + np.array([0.06, -0.05])
    return obj, np.array([obj[0] - 0.04, obj[1] + 0.06, u.height_offset + 0.15])


def slide_choose(u, xy, goal):
    g0 = u.initial_gripper_xpos
    obj = g0[:2] + np.array([0.1, 0.0])
    return obj, np.array([obj[0] + 0.4, obj[1], u.height_offset])


SCENARIOS = [
    ("FetchReach-v4", "random", keep, lambda s: RandomPolicy(s)),
    ("FetchReach-v4", "scripted", reach_scripted, lambda s: ReachPolicy()),
    ("FetchPush-v4", "random", keep, lambda s: RandomPolicy(s)),
    ("FetchPush-v4", "push", push_choose, lambda s: PushPolicy()),
    ("FetchPush-v4", "push_off_table", push_off_table_choose, lambda s: PushPolicy(push_limit=1.0, stop=0.0)),
    ("FetchPushDense-v4", "random", keep, lambda s: RandomPolicy(s)),
    ("FetchPickAndPlace-v4", "random", keep, lambda s: RandomPolicy(s)),
    ("FetchPickAndPlace-v4", "grasp", grasp_choose, lambda s: GraspPolicy()),
    ("FetchSlide-v4", "random", keep, lambda s: RandomPolicy(s)),
    ("FetchSlide-v4", "slide", slide_choose, lambda s: SlidePolicy(strike_steps=3, strike_speed=0.8, side=0.015)),
]


# --- recording ----------------------------------------------------------------------------------


def floats(x):
    out = [float(v) for v in np.asarray(x, dtype=np.float64).ravel()]
    assert all(math.isfinite(v) for v in out), out
    return out


def step_record(u, obs, reward, info, terminated, truncated):
    return {
        "observation": floats(obs["observation"]),
        "achieved_goal": floats(obs["achieved_goal"]),
        "desired_goal": floats(obs["desired_goal"]),
        "reward": None if reward is None else float(reward),
        "is_success": None if info is None else bool(info["is_success"]),
        "terminated": None if terminated is None else bool(terminated),
        "truncated": None if truncated is None else bool(truncated),
        "qpos": floats(u.data.qpos),
        "qvel": floats(u.data.qvel),
    }


def object_qpos_adr(u):
    jid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, "object0:joint")
    assert jid != -1
    assert int(u.model.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_FREE)
    return int(u.model.jnt_qposadr[jid])


def record(env_id, scenario, choose, make_policy):
    seed = SEEDS[env_id]
    env = gym.make(env_id)
    reset_obs, _ = env.reset(seed=seed)
    u = env.unwrapped

    sampled_xy = None
    adr = None
    if u.has_object:
        adr = object_qpos_adr(u)
        sampled_xy = u.data.qpos[adr : adr + 2].copy()
    object_xy, goal = choose(u, sampled_xy, u.goal.copy())
    goal = np.array(goal, dtype=np.float64)
    assert goal.shape == (3,)

    # The override, identical for every scenario.
    if u.has_object:
        object_xy = np.array(object_xy, dtype=np.float64)
        assert object_xy.shape == (2,)
        u.data.qpos[adr : adr + 2] = object_xy
    else:
        assert object_xy is None
    mujoco.mj_forward(u.model, u.data)
    u.goal = np.array(goal)
    obs = u._get_obs()

    if choose is keep:  # sanity: re-applying the sampled values must not change anything
        for k in obs:
            assert np.array_equal(obs[k], reset_obs[k]), (env_id, k)

    policy = make_policy(seed)
    steps = [step_record(u, obs, None, None, None, None)]
    actions = []
    for t in range(N_STEPS):
        a = f32_action(policy(obs, t))
        actions.append([float(v) for v in a])
        obs, reward, terminated, truncated, info = env.step(a)
        steps.append(step_record(u, obs, reward, info, terminated, truncated))
    env.close()

    assert steps[-1]["truncated"] is True and not any(s["truncated"] for s in steps[1:-1])
    fixture = {
        "env_id": env_id,
        "scenario": scenario,
        "reset_seed": seed,
        "object_xy": None if object_xy is None else floats(object_xy),
        "goal": floats(goal),
        "actions": actions,
        "steps": steps,
    }
    return fixture


def dump(fixture, path):
    """Compact JSON, one action / one step per line (json writes floats with float.__repr__)."""
    c = dict(separators=(",", ":"))
    head = {k: v for k, v in fixture.items() if k not in ("actions", "steps")}
    lines = ["{"]
    for k, v in head.items():
        lines.append(f"{json.dumps(k)}:{json.dumps(v, **c)},")
    lines.append('"actions":[')
    lines.append(",\n".join(json.dumps(a, **c) for a in fixture["actions"]))
    lines.append("],")
    lines.append('"steps":[')
    lines.append(",\n".join(json.dumps(s, **c) for s in fixture["steps"]))
    lines.append("]")
    lines.append("}")
    text = "\n".join(lines) + "\n"
    assert json.loads(text) == fixture
    with open(path, "w") as f:
        f.write(text)
    return len(text)


def summary(fx):
    steps = fx["steps"]
    n_success = sum(1 for s in steps[1:] if s["is_success"])
    first = next((i for i, s in enumerate(steps) if s["is_success"]), None)
    extra = ""
    if fx["object_xy"] is not None:
        zs = [s["achieved_goal"][2] for s in steps]
        extra = f" object z min {min(zs):.3f}"
        fingers = [s["observation"][9] + s["observation"][10] for s in steps]
        extra += f" finger width {min(fingers):.4f}..{max(fingers):.4f}"
    d_end = np.linalg.norm(np.array(steps[-1]["achieved_goal"]) - np.array(fx["goal"]))
    return f"success steps {n_success:2d}/50 (first at step {first}), final distance {d_end:.3f}{extra}"


# --- AntMaze -----------------------------------------------------------------------------------
# Each fixture goes through the path the Rust side reproduces as "reset with an explicit start xy
# and goal":
#
#     env = gym.make(env_id); env.reset(seed=SEED); u = env.unwrapped
#     u.goal = goal; u.update_target_site_pos()
#     u.reset_pos = start_xy; u.ant_env.init_qpos[:2] = start_xy
#     ant_obs, _ = u.ant_env.reset(seed=SEED)   # mj_resetData, qpos = init_qpos, qvel = 0, mj_forward
#     reset observation = u._get_obs(ant_obs)
#     then n_steps env.step(action) calls through the wrapped env.
#
# That is exactly the tail of AntMazeEnv.reset with the goal and start replaced (the Ant's reset
# noise scale is 0). For "random" the override writes back what the env sampled, and the reset
# observation is checked to be unchanged. Actions are NOT clipped here: the env passes them to
# MuJoCo, which clamps ctrl to the motors' ctrlrange; the "gait" ones overshoot [-1, 1] on purpose.

MAZE_SEEDS = {
    "AntMaze_UMaze-v5": 21,
    "AntMaze_UMazeDense-v5": 22,
    "AntMaze_UMaze-v4": 23,
    "AntMaze_Medium-v5": 24,
    "PointMaze_UMaze-v3": 31,
    "PointMaze_UMazeDense-v3": 32,
    "PointMaze_Medium-v3": 33,
    "PointMaze_Large-v3": 34,
    "PointMaze_Medium_Diverse_GR-v3": 35,
}

# Custom maps given as gym.make(id, maze_map=...) keyword arguments (Gymnasium's spelling).
FIXED_U_MAZE = [[1, 1, 1, 1, 1], [1, "r", 0, 0, 1], [1, 1, 1, 0, 1], [1, "g", 0, 0, 1], [1, 1, 1, 1, 1]]
# Medium with a fixed start in the top-left corner, goal cells in the far (bottom-right) region,
# and two "c" cells (both start and goal) in the middle.
FIXED_MEDIUM_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, "r", 0, 1, 1, 0, 0, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 0, 0, "c", 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, "c", 1, "g", 1],
    [1, 0, 0, 0, 1, "g", "g", 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
]


def maze_action(a, dim):
    a = np.asarray(a, dtype=np.float32)
    assert a.shape == (dim,)
    return a


class MazeRandomPolicy:
    def __init__(self, seed, dim=8):
        self.rng = np.random.default_rng(seed)
        self.dim = dim

    def __call__(self, obs, t):
        return self.rng.uniform(-1.0, 1.0, size=self.dim).astype(np.float32)


class PushPolicy:
    """Constant force along `first` for `switch` steps, then along `second`: the ball reaches the
    velocity clip (5 m/s) within ~20 steps and is pushed into walls and corners."""

    def __init__(self, first, second, switch):
        self.first, self.second, self.switch = np.array(first), np.array(second), switch

    def __call__(self, obs, t):
        return self.first if t < self.switch else self.second


class GaitPolicy:
    """Open-loop sinusoid per motor (hips and ankles out of phase), amplitude 1.3: it walks the
    ant about, pushes it against walls, and sends values outside [-1, 1] (clamped by MuJoCo)."""

    def __init__(self, period=16.0, amplitude=1.3):
        self.period = period
        self.amplitude = amplitude
        self.phase = np.array([0.0, 0.5, 0.5, 1.0, 1.0, 1.5, 1.5, 0.0]) * np.pi

    def __call__(self, obs, t):
        return self.amplitude * np.sin(2.0 * np.pi * t / self.period + self.phase)


def keep_maze(u, start_xy, goal):
    return start_xy, goal


def umaze_wall_choose(u, start_xy, goal):
    # Cell (1, 1) of U_MAZE is centred at (-4, 4); the wall row above starts at y = 6. The start is
    # inside Python's own reset range (centre +- 1) and close enough to the wall for the legs to hit
    # it; the goal is 0.39 away, so is_success starts true and flips as the ant moves.
    start = np.array([-4.6, 5.0])
    return start, start + np.array([0.3, -0.25])


def medium_corner_choose(u, start_xy, goal):
    # MEDIUM_MAZE cell (1, 1) is centred at (-12, 12), walls at x < -14 and y > 14: start in its
    # corner (the edge of Python's reset range), goal in cell (1, 2).
    return np.array([-12.95, 12.95]), np.array([-8.0, 12.0])


def point_umaze_wall_choose(u, start_xy, goal):
    # U_MAZE at scale 1: cell (1, 1) is centred at (-1, 1); the wall row above starts at y = 1.5.
    return np.array([-1.2, 1.1]), np.array([1.0, -1.0])


def point_medium_corner_choose(u, start_xy, goal):
    # MEDIUM_MAZE cell (1, 1) is centred at (-2.5, 2.5), walls at x < -3 and y > 3.
    return np.array([-2.74, 2.74]), np.array([2.5, -2.5])


def point_large_corner_choose(u, start_xy, goal):
    # LARGE_MAZE cell (7, 10) is centred at (4.5, -3), walls at x > 5 and y < -3.5.
    return np.array([4.74, -3.24]), np.array([-4.5, 3.0])


def far_corner_goal(u, start_xy, goal):
    # Keep the sampled start; the goal in the far corner of the map, so the ball travels.
    return start_xy, np.array(u.maze.cell_rowcol_to_xy(np.array([u.maze.map_length - 2, u.maze.map_width - 2])))


# (env_id, scenario, n_steps, choose(u, sampled_start_xy, sampled_goal) -> (start_xy, goal), policy,
#  make kwargs, reset seed (default MAZE_SEEDS[env_id]))
MAZE_SCENARIOS = [
    ("AntMaze_UMaze-v5", "random", 100, keep_maze, lambda s: MazeRandomPolicy(s), {}, None),
    ("AntMaze_UMaze-v5", "gait_wall", 100, umaze_wall_choose, lambda s: GaitPolicy(), {}, None),
    ("AntMaze_UMazeDense-v5", "random", 30, keep_maze, lambda s: MazeRandomPolicy(s), {}, None),
    ("AntMaze_UMaze-v4", "gait_wall", 30, umaze_wall_choose, lambda s: GaitPolicy(), {}, None),
    ("AntMaze_Medium-v5", "random", 100, keep_maze, lambda s: MazeRandomPolicy(s), {}, None),
    ("AntMaze_Medium-v5", "gait_corner", 100, medium_corner_choose, lambda s: GaitPolicy(period=12.0), {}, None),
    # The fixed-start U-maze (start and goal drawn by the env from the "r" and "g" cells).
    ("AntMaze_UMaze-v5", "fixed_start_random", 100, keep_maze, lambda s: MazeRandomPolicy(s),
     {"maze_map": FIXED_U_MAZE}, 25),
    ("AntMaze_UMaze-v5", "fixed_start_gait", 100, keep_maze, lambda s: GaitPolicy(period=10.0),
     {"maze_map": FIXED_U_MAZE}, 26),
    # Ant-v5's options that AntMaze-v5 forwards: no contact forces in the observation, 10 MuJoCo
    # steps per env step.
    ("AntMaze_UMaze-v5", "no_contact_forces_frame_skip_10", 100, umaze_wall_choose,
     lambda s: GaitPolicy(), {"include_cfrc_ext_in_observation": False, "frame_skip": 10}, None),
    ("PointMaze_UMaze-v3", "random", 250, keep_maze, lambda s: MazeRandomPolicy(s, 2), {}, None),
    ("PointMaze_UMaze-v3", "random_seed2", 250, keep_maze, lambda s: MazeRandomPolicy(s, 2), {}, 36),
    ("PointMaze_UMaze-v3", "push_wall", 150, point_umaze_wall_choose,
     lambda s: PushPolicy([0.3, 1.0], [1.0, -0.2], 60), {}, None),
    ("PointMaze_UMazeDense-v3", "random", 60, keep_maze, lambda s: MazeRandomPolicy(s, 2), {}, None),
    ("PointMaze_Medium-v3", "random", 300, far_corner_goal, lambda s: MazeRandomPolicy(s, 2), {}, None),
    ("PointMaze_Medium-v3", "push_corner", 150, point_medium_corner_choose,
     lambda s: PushPolicy([-1.0, 1.0], [1.0, 0.4], 80), {}, None),
    ("PointMaze_Large-v3", "random", 300, keep_maze, lambda s: MazeRandomPolicy(s, 2), {}, None),
    ("PointMaze_Large-v3", "push_corner", 150, point_large_corner_choose,
     lambda s: PushPolicy([1.0, -1.0], [-0.6, -1.0], 90), {}, None),
    ("PointMaze_Medium_Diverse_GR-v3", "random", 200, keep_maze, lambda s: MazeRandomPolicy(s, 2), {}, None),
    ("PointMaze_UMaze-v3", "fixed_start_random", 250, keep_maze, lambda s: MazeRandomPolicy(s, 2),
     {"maze_map": FIXED_U_MAZE}, 37),
    ("PointMaze_Medium-v3", "fixed_start_c_cells", 300, keep_maze, lambda s: MazeRandomPolicy(s, 2),
     {"maze_map": FIXED_MEDIUM_MAZE}, 38),
    ("PointMaze_Medium-v3", "fixed_start_c_cells_seed2", 300, keep_maze,
     lambda s: MazeRandomPolicy(s, 2), {"maze_map": FIXED_MEDIUM_MAZE}, 39),
]


def maze_step_record(obs, reward, is_success, terminated, truncated):
    """As step_record, without qpos / qvel: for the Ant they are achieved_goal ++ observation[:13]
    and observation[13:27] (checked while recording)."""
    return {
        "observation": floats(obs["observation"]),
        "achieved_goal": floats(obs["achieved_goal"]),
        "desired_goal": floats(obs["desired_goal"]),
        "reward": None if reward is None else float(reward),
        "is_success": None if is_success is None else bool(is_success),
        "terminated": None if terminated is None else bool(terminated),
        "truncated": None if truncated is None else bool(truncated),
    }


def record_maze(env_id, scenario, n_steps, choose, make_policy, kwargs, seed):
    seed = MAZE_SEEDS[env_id] if seed is None else seed
    env = gym.make(env_id, **kwargs)
    reset_obs, _ = env.reset(seed=seed)
    u = env.unwrapped
    assert u.continuing_task and not u.reset_target  # the registered defaults
    point = hasattr(u, "point_env")
    robot = u.point_env if point else u.ant_env
    action_dim = 2 if point else 8

    start_xy, goal = choose(u, u.reset_pos.copy(), u.goal.copy())
    start_xy = np.array(start_xy, dtype=np.float64)
    goal = np.array(goal, dtype=np.float64)
    assert start_xy.shape == (2,) and goal.shape == (2,)

    # The override, identical for every scenario.
    u.goal = goal.copy()
    u.update_target_site_pos()
    u.reset_pos = start_xy.copy()
    robot.init_qpos[:2] = start_xy
    robot_obs, _ = robot.reset(seed=seed)
    obs = u._get_obs(robot_obs)

    if choose is keep_maze:  # sanity: re-applying the sampled values must not change anything
        for k in obs:
            assert np.array_equal(obs[k], reset_obs[k]), (env_id, k)

    walls = {i for i in range(u.model.ngeom) if u.model.geom(i).name.startswith("block_")}
    policy = make_policy(seed)
    steps = [maze_step_record(obs, None, None, None, None)]
    actions = []
    wall_contact_steps = 0
    for t in range(n_steps):
        a = maze_action(policy(obs, t), action_dim)
        actions.append([float(v) for v in a])
        obs, reward, terminated, truncated, info = env.step(a)
        steps.append(maze_step_record(obs, reward, info["success"], terminated, truncated))
        # The qpos / qvel the fixture leaves out are parts of the observation.
        if point:
            assert np.array_equal(u.data.qpos, obs["observation"][:2])
            assert np.array_equal(u.data.qvel, obs["observation"][2:4])
        else:
            assert np.array_equal(u.data.qpos, np.concatenate([obs["achieved_goal"], obs["observation"][:13]]))
            assert np.array_equal(u.data.qvel, obs["observation"][13:27])
        contacts = u.data.contact[: u.data.ncon]
        wall_contact_steps += any(int(g) in walls for g in np.concatenate([contacts.geom1, contacts.geom2]))
    env.close()
    print(f"  {env_id} {scenario}: {wall_contact_steps} steps touching a wall")

    assert not any(s["terminated"] or s["truncated"] for s in steps[1:])
    return {
        "env_id": env_id,
        "scenario": scenario,
        "env_kwargs": kwargs,
        "reset_seed": seed,
        "start_xy": floats(start_xy),
        "goal": floats(goal),
        "actions": actions,
        "steps": steps,
    }


def maze_summary(fx):
    steps = fx["steps"]
    n_success = sum(1 for s in steps[1:] if s["is_success"])
    xy = np.array([s["achieved_goal"] for s in steps])
    travel = np.linalg.norm(xy[-1] - xy[0])
    if fx["env_id"].startswith("PointMaze"):
        speed = max(np.linalg.norm(s["observation"][2:4]) for s in steps)
        return f"success steps {n_success:3d}/{len(steps) - 1}, travel {travel:.2f} m, top speed {speed:.2f} m/s"
    z = [s["observation"][0] for s in steps]
    contacts = sum(1 for s in steps if any(v != 0.0 for v in s["observation"][27:]))
    return (
        f"success steps {n_success:3d}/{len(steps) - 1}, travel {travel:.2f} m, torso z "
        f"{min(z):.2f}..{max(z):.2f}, steps with contact forces {contacts}"
    )


def main(argv):
    # Arguments: fixture names, or the groups "fetch" / "antmaze" / "pointmaze" / "mazes"; none
    # records everything.
    only = set(argv[1:])
    os.makedirs(OUT_DIR, exist_ok=True)
    for directory in MAZE_OUT_DIRS:
        os.makedirs(directory, exist_ok=True)
    total = 0
    print(f"mujoco {mujoco.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}")
    for env_id, scenario, choose, make_policy in SCENARIOS:
        name = f"{env_id}__{scenario}"
        if only and name not in only and "fetch" not in only:
            continue
        fx = record(env_id, scenario, choose, make_policy)
        path = os.path.join(OUT_DIR, name + ".json")
        size = dump(fx, path)
        total += size
        print(f"{name}.json  {size / 1024:6.1f} KiB  {summary(fx)}")
    for env_id, scenario, n_steps, choose, make_policy, kwargs, seed in MAZE_SCENARIOS:
        name = f"{env_id}__{scenario}"
        group = "pointmaze" if env_id.startswith("PointMaze") else "antmaze"
        if only and name not in only and group not in only and "mazes" not in only:
            continue
        fx = record_maze(env_id, scenario, n_steps, choose, make_policy, kwargs, seed)
        size = dump(fx, os.path.join(OUT_DIR, group, name + ".json"))
        total += size
        print(f"{group}/{name}.json  {size / 1024:6.1f} KiB  {maze_summary(fx)}")
    print(f"total {total / 1024:.1f} KiB")


if __name__ == "__main__":
    main(sys.argv)
