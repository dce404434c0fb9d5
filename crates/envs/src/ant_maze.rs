//! The Ant robot of the Gymnasium-Robotics AntMaze tasks (v5, and v4's 27-value observation),
//! ported from gymnasium-robotics 1.4.2 (`envs/maze/ant_maze_v5.py`) on Gymnasium 1.4.0's Ant
//! (`envs/mujoco/ant_v5.py`, `envs/mujoco/mujoco_env.py`, `assets/ant.xml`). The maze, the
//! sampling and the episode logic are shared with PointMaze in [`crate::maze_env`].
//!
//! Step (Python `AntMazeEnv.step` -> `AntEnv.step` -> `MujocoEnv.do_simulation`):
//! `ctrl = action`; 5 x `mj_step` (RK4, 0.01 s); `mj_rnePostConstraint`; observation
//! `qpos[2..] ++ qvel ++ clip(cfrc_ext[1..], -1, 1)` (v5; v4 stops after qvel), achieved goal
//! `qpos[0..2]`.

/// World units per maze cell (`maze_size_scaling=4` in `ant_maze_v5.py`).
pub const MAZE_SIZE_SCALING: f64 = 4.0;
/// Unscaled wall height (`maze_height=0.5`).
pub const MAZE_HEIGHT: f64 = 0.5;
/// MuJoCo steps per env step (`AntEnv` `frame_skip=5`; with ant.xml's 0.01 s, dt = 0.05 s).
pub const FRAME_SKIP: usize = 5;
/// `contact_force_range`: every `cfrc_ext` value is clipped into it.
pub const CONTACT_FORCE_RANGE: (f64, f64) = (-1.0, 1.0);
/// A sampled start cell's centre is more than this from the goal (`0.5 * maze_size_scaling`).
pub const MIN_RESET_GOAL_DISTANCE: f64 = 0.5 * MAZE_SIZE_SCALING;
pub const ACTION_DIM: usize = 8;
/// `qpos` of the Ant: torso free joint (7) + 8 hinges.
pub(crate) const QPOS_DIM: usize = 15;
pub(crate) const QVEL_DIM: usize = 14;
/// Bodies of the Ant model, world included: `cfrc_ext[1..]` has `6 * 13` values.
pub(crate) const BODY_COUNT: usize = 14;
/// Registered episode lengths: 700 steps (UMaze, Open), 1000 (Medium, Large).
pub const UMAZE_EPISODE_STEPS: usize = 700;
pub const LARGE_EPISODE_STEPS: usize = 1000;

pub use crate::maze_env::{DISTANCE_THRESHOLD, POSITION_NOISE_RANGE};

/// Whether the torso's own z axis points below the horizon, from the free joint's quaternion
/// `qpos[3..7]` (w, x, y, z): the world-z component of the rotated z axis is
/// `1 - 2 (x^2 + y^2)`. Ant-v5's health test (torso height in `healthy_z_range` = [0.2, 1.0])
/// misses this case: an Ant on its back rests its torso at ~0.25 m, inside the range, and cannot
/// right itself with its legs in the air.
pub fn is_flipped(qpos: &[f64]) -> bool {
    let (x, y) = (qpos[4], qpos[5]);
    1.0 - 2.0 * (x * x + y * y) < 0.0
}

/// Named pieces of the observation, in Gymnasium's concatenation order.
pub mod layout {
    use std::ops::Range;
    /// `qpos[2..15]`: torso z, torso quaternion (w, x, y, z), 8 hinge angles.
    pub const QPOS: Range<usize> = 0..13;
    /// `qvel[0..14]`: torso linear and angular velocity, 8 hinge velocities.
    pub const QVEL: Range<usize> = 13..27;
    /// v5 only: `clip(cfrc_ext[1..14], -1, 1)`, 6 values per body (torque, then force).
    pub const CONTACT_FORCES: Range<usize> = 27..105;
}

/// Which registered version's observation: the physics is the same (v4's and v5's `AntEnv` run
/// the same model, step and reset; checked against both Python versions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AntMazeVersion {
    /// 27 values: `qpos[2..] ++ qvel` (`AntMaze_*-v4`, or v5 with
    /// `include_cfrc_ext_in_observation=False`).
    V4,
    /// 105 values: v4's plus the 78 clipped contact forces (`AntMaze_*-v5`, the default).
    V5,
}
