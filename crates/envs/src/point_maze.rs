//! The point mass of the Gymnasium-Robotics PointMaze tasks (v3), ported from gymnasium-robotics
//! 1.4.2 (`envs/maze/point_maze.py`, `envs/maze/point.py`, `envs/assets/point/point.xml`). The
//! maze, the sampling and the episode logic are shared with AntMaze in [`crate::maze_env`].
//!
//! Step (Python `PointMazeEnv.step` -> `PointEnv.step`): clip the action to [-1, 1]; clip qvel
//! to [-5, 5] and `mj_forward` (`_clip_velocity` -> `set_state`); `ctrl = action`; 1 x `mj_step`
//! (Euler, 0.01 s); `mj_rnePostConstraint`; observation `qpos ++ qvel` (the ball's x, y and
//! their velocities), achieved goal `qpos[0..2]`.

/// World units per maze cell (`maze_size_scaling=1` in `point_maze.py`).
pub const MAZE_SIZE_SCALING: f64 = 1.0;
/// Unscaled wall height (`maze_height=0.4`).
pub const MAZE_HEIGHT: f64 = 0.4;
/// MuJoCo steps per env step (`PointEnv` `frame_skip=1`; with point.xml's 0.01 s, dt = 0.01 s).
pub const FRAME_SKIP: usize = 1;
/// `_clip_velocity`: the ball's velocity is clipped into this range before every step.
pub const VELOCITY_LIMIT: f64 = 5.0;
/// A sampled start cell's centre is more than this from the goal (`0.5 * maze_size_scaling`).
pub const MIN_RESET_GOAL_DISTANCE: f64 = 0.5 * MAZE_SIZE_SCALING;
pub const ACTION_DIM: usize = 2;
/// `qpos` and `qvel` of the ball: the slide joints `ball_x`, `ball_y`.
pub(crate) const QPOS_DIM: usize = 2;
/// Registered episode lengths: 300 steps (UMaze, Open), 600 (Medium), 800 (Large).
pub const UMAZE_EPISODE_STEPS: usize = 300;
pub const MEDIUM_EPISODE_STEPS: usize = 600;
pub const LARGE_EPISODE_STEPS: usize = 800;

/// Named pieces of the observation, in Gymnasium's concatenation order.
pub mod layout {
    use std::ops::Range;
    /// `qpos`: the ball's x, y (also the achieved goal).
    pub const QPOS: Range<usize> = 0..2;
    /// `qvel`: the ball's x and y velocity.
    pub const QVEL: Range<usize> = 2..4;
}
