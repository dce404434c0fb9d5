//! The Gymnasium-Robotics AntMaze tasks (v5, and v4's 27-value observation), ported step for
//! step from gymnasium-robotics 1.4.2 (`envs/maze/ant_maze_v5.py`, `envs/maze/maze_v4.py`) on
//! Gymnasium 1.4.0's Ant (`envs/mujoco/ant_v5.py`, `envs/mujoco/mujoco_env.py`, `assets/ant.xml`).
//!
//! The model is `ant.xml` with the maze's walls appended ([`Maze::model_xml`]), generated in
//! memory and loaded through a MuJoCo virtual file system. One [`AntMazeEnv`] runs every map; the
//! Python constructor arguments that change behaviour are [`AntMazeOptions`]. Nothing is
//! allocated or looked up by name in a step. Comments marked "Faithful" keep Python's order
//! where a natural rewrite would drift.
//!
//! Step (Python `AntMazeEnv.step` -> `AntEnv.step` -> `MujocoEnv.do_simulation`):
//! `ctrl = action`; 5 x `mj_step` (RK4, 0.01 s); `mj_rnePostConstraint`; observation
//! `qpos[2..] ++ qvel ++ clip(cfrc_ext[1..], -1, 1)` (v5; v4 stops after qvel), achieved goal
//! `qpos[0..2]`; reward / terminated / success from the distance to the goal; then
//! `update_goal` (a no-op with the registered defaults).

use crate::assets::AssetDir;
use crate::maze::{Maze, MazeMap};
use crate::sim::{ObjectKind, Sim, SimError, new_warning};
use dynagoal_core::env::{validate_action, validate_goal, validate_reset};
use dynagoal_core::{
    EnvError, EnvSpec, GoalEnv, GoalObservation, GoalReward, ResetOptions, RewardShape,
    StepOutcome, SuccessBoundary,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// World units per maze cell (`maze_size_scaling=4` in `ant_maze_v5.py`).
pub const MAZE_SIZE_SCALING: f64 = 4.0;
/// Unscaled wall height (`maze_height=0.5`).
pub const MAZE_HEIGHT: f64 = 0.5;
/// Goals and starts are a cell centre plus `U(-r, r) * MAZE_SIZE_SCALING` per axis
/// (`position_noise_range=0.25`).
pub const POSITION_NOISE_RANGE: f64 = 0.25;
/// MuJoCo steps per env step (`AntEnv` `frame_skip=5`; with ant.xml's 0.01 s, dt = 0.05 s).
pub const FRAME_SKIP: usize = 5;
/// Success, the sparse reward and termination use `distance <= 0.45` (the docs say 0.5).
pub const DISTANCE_THRESHOLD: f64 = 0.45;
/// `contact_force_range`: every `cfrc_ext` value is clipped into it.
pub const CONTACT_FORCE_RANGE: (f64, f64) = (-1.0, 1.0);
/// A sampled start cell's centre is more than this from the goal (`0.5 * maze_size_scaling`).
pub const MIN_RESET_GOAL_DISTANCE: f64 = 0.5 * MAZE_SIZE_SCALING;
pub const ACTION_DIM: usize = 8;
pub const GOAL_DIM: usize = 2;
/// `qpos` of the Ant: torso free joint (7) + 8 hinges.
const QPOS_DIM: usize = 15;
const QVEL_DIM: usize = 14;
/// Bodies of the Ant model, world included: `cfrc_ext[1..]` has `6 * 13` values.
const BODY_COUNT: usize = 14;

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

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MazeRewardType {
    /// `1` when the torso is within 0.45 of the goal, else `0` (the registered default).
    Sparse,
    /// `exp(-distance)` (the `...Dense-v5` ids).
    Dense,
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

/// The `AntMazeEnv` constructor arguments that change behaviour; `Default` is the registered
/// `AntMaze_*-v5` configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AntMazeOptions {
    pub reward_type: MazeRewardType,
    pub version: AntMazeVersion,
    /// `continuing_task` (default true): the episode never terminates; when false, it terminates
    /// as soon as the goal is reached.
    pub continuing_task: bool,
    /// `reset_target` (default false): with `continuing_task`, a reached goal is replaced by a new
    /// sampled one (at least 0.45 from the torso) after the step that reached it.
    pub reset_target: bool,
}

impl Default for AntMazeOptions {
    fn default() -> Self {
        Self {
            reward_type: MazeRewardType::Sparse,
            version: AntMazeVersion::V5,
            continuing_task: true,
            reset_target: false,
        }
    }
}

impl AntMazeOptions {
    /// The Gymnasium id of a map under these options, e.g. `AntMaze_UMazeDense-v5`. Ids name
    /// only registered configurations; other `continuing_task` / `reset_target` values get the
    /// same id as the defaults.
    pub fn id(&self, map: &MazeMap) -> String {
        let suffix = match self.reward_type {
            MazeRewardType::Sparse => "",
            MazeRewardType::Dense => "Dense",
        };
        let version = match self.version {
            AntMazeVersion::V4 => "v4",
            AntMazeVersion::V5 => "v5",
        };
        format!("AntMaze_{}{suffix}-{version}", map.name)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AntMazeError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("{0}")]
    Assets(String),
    #[error("cannot read the Ant model {path}: {source}; rerun scripts/setup.sh to fetch it again")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "the Ant model {path} has no single </worldbody> to append the maze to; rerun \
         scripts/setup.sh to fetch Gymnasium 1.4.0's ant.xml again"
    )]
    NoWorldbody { path: String },
    #[error(
        "the Ant model has {got} {what}, Gymnasium 1.4.0's ant.xml has {expected}; rerun \
         scripts/setup.sh to fetch it again"
    )]
    UnexpectedModel {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error(
        "maze map {map} has no {kind} cell; mark one with Cell::Combined (or leave Cell::Empty \
         cells and no Reset/Goal/Combined ones at all)"
    )]
    EmptyMap {
        map: &'static str,
        kind: &'static str,
    },
}

pub struct AntMazeEnv {
    options: AntMazeOptions,
    maze: Maze,
    spec: EnvSpec,
    sim: Sim,
    /// `AntEnv.init_qpos` before the start xy is written: the model's `qpos0`.
    initial_qpos: Vec<f64>,
    goal: [f64; 2],
    rng: ChaCha8Rng,
    elapsed_steps: usize,
    is_reset: bool,
}

impl AntMazeEnv {
    pub fn new(
        map: &MazeMap,
        options: AntMazeOptions,
        assets: &AssetDir,
    ) -> Result<Self, AntMazeError> {
        let path = assets.ant_model().map_err(AntMazeError::Assets)?;
        let robot_xml = std::fs::read_to_string(&path).map_err(|source| AntMazeError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let maze = Maze::new(map, MAZE_SIZE_SCALING, MAZE_HEIGHT);
        for (kind, locations) in [
            ("goal", maze.goal_locations()),
            ("reset", maze.reset_locations()),
        ] {
            if locations.is_empty() {
                return Err(AntMazeError::EmptyMap {
                    map: map.name,
                    kind,
                });
            }
        }
        let xml = maze
            .model_xml(&robot_xml)
            .ok_or_else(|| AntMazeError::NoWorldbody {
                path: path.display().to_string(),
            })?;
        let sim = Sim::load_xml_string(&format!("ant_maze_{}.xml", map.name), &xml)?;
        for (what, expected, got) in [
            ("qpos values", QPOS_DIM, sim.nq()),
            ("velocities", QVEL_DIM, sim.nv()),
            ("actuators", ACTION_DIM, sim.nu()),
            ("bodies", BODY_COUNT, sim.nbody()),
        ] {
            if got != expected {
                return Err(AntMazeError::UnexpectedModel {
                    what,
                    expected,
                    got,
                });
            }
        }
        // The achieved goal is `qpos[0..2]`; that is the torso's free joint only if it comes first.
        let root = sim.id(ObjectKind::Joint, "root")?;
        if sim.jnt_qposadr(root) != 0 {
            return Err(AntMazeError::UnexpectedModel {
                what: "as the root joint's qpos address",
                expected: 0,
                got: sim.jnt_qposadr(root),
            });
        }
        let observation_dim = match options.version {
            AntMazeVersion::V4 => layout::QVEL.end,
            AntMazeVersion::V5 => layout::CONTACT_FORCES.end,
        };
        let spec = EnvSpec {
            id: options.id(map),
            observation_dim,
            goal_dim: GOAL_DIM,
            action_dim: ACTION_DIM,
            action_low: -1.0,
            action_high: 1.0,
            max_episode_steps: map.max_episode_steps,
            dt: FRAME_SKIP as f64 * sim.timestep(),
            reward: GoalReward {
                shape: match options.reward_type {
                    MazeRewardType::Sparse => RewardShape::SparseZeroOne,
                    MazeRewardType::Dense => RewardShape::DenseExpNegativeDistance,
                },
                threshold: DISTANCE_THRESHOLD,
                success_boundary: SuccessBoundary::Inclusive,
            },
            can_terminate: !options.continuing_task,
            // The torso's xy is the achieved goal, not part of the observation.
            effector_position: None,
        };
        Ok(Self {
            options,
            maze,
            spec,
            initial_qpos: sim.qpos().to_vec(),
            sim,
            goal: [0.0; 2],
            rng: ChaCha8Rng::seed_from_u64(0),
            elapsed_steps: 0,
            is_reset: false,
        })
    }

    pub fn options(&self) -> &AntMazeOptions {
        &self.options
    }

    pub fn maze(&self) -> &Maze {
        &self.maze
    }

    /// The current episode's goal (it changes within an episode only with `reset_target`).
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// Full MuJoCo state, for golden tests and debugging.
    pub fn qpos(&self) -> &[f64] {
        self.sim.qpos()
    }
    pub fn qvel(&self) -> &[f64] {
        self.sim.qvel()
    }

    /// `add_xy_position_noise`: x noise first, then y.
    fn add_position_noise(&mut self, mut xy: [f64; 2]) -> [f64; 2] {
        for value in &mut xy {
            *value += self
                .rng
                .random_range(-POSITION_NOISE_RANGE..POSITION_NOISE_RANGE)
                * MAZE_SIZE_SCALING;
        }
        xy
    }

    /// `generate_target_goal` plus noise.
    fn sample_goal(&mut self) -> [f64; 2] {
        let locations = self.maze.goal_locations();
        let cell = locations[self.rng.random_range(0..locations.len())];
        self.add_position_noise(cell)
    }

    /// `generate_reset_pos` plus noise: a reset cell whose centre is more than 2 m from the
    /// (noisy) goal, by rejection as Python does. Python loops forever when no reset cell is that
    /// far (possible only with an explicit goal next to a single-reset-cell map's start); we
    /// then draw from all reset cells instead.
    fn sample_start(&mut self) -> [f64; 2] {
        let goal = self.goal;
        let far = |cell: &[f64; 2]| GoalReward::distance(cell, &goal) > MIN_RESET_GOAL_DISTANCE;
        let locations = self.maze.reset_locations();
        let any_far = locations.iter().any(far);
        let cell = loop {
            let cell = locations[self.rng.random_range(0..locations.len())];
            if !any_far || far(&cell) {
                break cell;
            }
        };
        self.add_position_noise(cell)
    }

    fn write_observation(&self, out: &mut GoalObservation) {
        let qpos = self.sim.qpos();
        let qvel = self.sim.qvel();
        out.observation.resize(self.spec.observation_dim, 0.0);
        out.achieved_goal.resize(GOAL_DIM, 0.0);
        out.desired_goal.resize(GOAL_DIM, 0.0);
        let obs = &mut out.observation;
        obs[layout::QPOS].copy_from_slice(&qpos[2..]);
        obs[layout::QVEL].copy_from_slice(qvel);
        if self.options.version == AntMazeVersion::V5 {
            let (low, high) = CONTACT_FORCE_RANGE;
            // Faithful: `cfrc_ext` as last computed; after a reset that is mj_resetData's zeros
            // (Python's reset runs only mj_forward, which does not fill it).
            let forces = &self.sim.cfrc_ext()[6..];
            for (o, &f) in obs[layout::CONTACT_FORCES].iter_mut().zip(forces) {
                *o = f.clamp(low, high);
            }
        }
        out.achieved_goal.copy_from_slice(&qpos[..2]);
        out.desired_goal.copy_from_slice(&self.goal);
    }
}

impl GoalEnv for AntMazeEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// `MazeEnv.reset` then `AntEnv.reset`: goal (cell + noise), start (cell + noise), then
    /// `mj_resetData`, `qpos = init_qpos` with the start xy, `qvel = 0`, `mj_forward`.
    /// `options.goal` replaces the sampled goal, `options.initial_xy` the torso's sampled xy.
    fn reset(&mut self, options: &ResetOptions, out: &mut GoalObservation) -> Result<(), EnvError> {
        validate_reset(&self.spec, options)?;
        if let Some(seed) = options.seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        // Faithful: the goal is drawn first; the start is drawn away from the noisy goal.
        self.goal = match &options.goal {
            Some(goal) => [goal[0], goal[1]],
            None => self.sample_goal(),
        };
        let start = match options.initial_xy {
            Some(xy) => xy,
            None => self.sample_start(),
        };
        self.sim.reset_data();
        self.sim.qpos_mut().copy_from_slice(&self.initial_qpos);
        self.sim.qpos_mut()[..2].copy_from_slice(&start);
        self.sim.qvel_mut().fill(0.0);
        self.sim.forward();
        self.elapsed_steps = 0;
        self.is_reset = true;
        self.write_observation(out);
        Ok(())
    }

    /// Replaces the goal. Python would also move the `target` site (`update_target_site_pos`);
    /// that site is drawn only, it has no effect on the physics or the observation, so it stays.
    fn set_goal(&mut self, goal: &[f64], out: &mut GoalObservation) -> Result<(), EnvError> {
        validate_goal(&self.spec, goal)?;
        if !self.is_reset {
            return Err(EnvError::NotReset(self.spec.id.clone()));
        }
        self.goal = [goal[0], goal[1]];
        out.desired_goal.copy_from_slice(&self.goal);
        Ok(())
    }

    fn step(&mut self, action: &[f32], out: &mut GoalObservation) -> Result<StepOutcome, EnvError> {
        validate_action(&self.spec, action)?;
        if !self.is_reset {
            return Err(EnvError::NotReset(self.spec.id.clone()));
        }
        // `do_simulation`: Python writes the raw action into ctrl and MuJoCo clamps it to the
        // motors' ctrlrange [-1, 1] when computing forces; clipping first gives the same forces.
        let (low, high) = (self.spec.action_low, self.spec.action_high);
        for (ctrl, &a) in self.sim.ctrl_mut().iter_mut().zip(action) {
            *ctrl = f64::from(a.clamp(low, high));
        }
        let warnings_before = self.sim.warning_counts();
        for _ in 0..FRAME_SKIP {
            self.sim.step();
        }
        // Faithful: `_step_mujoco_simulation` fills cfrc_ext once, after the last substep.
        self.sim.rne_post_constraint();
        let warning = new_warning(&warnings_before, &self.sim.warning_counts());

        self.elapsed_steps += 1;
        self.write_observation(out);
        let distance = GoalReward::distance(&out.achieved_goal, &out.desired_goal);
        let reached = self.spec.reward.success_from_distance(distance);
        let outcome = StepOutcome {
            reward: self.spec.reward.reward_from_distance(distance),
            terminated: !self.options.continuing_task && reached,
            truncated: self.elapsed_steps >= self.spec.max_episode_steps,
            is_success: reached,
            warning,
        };
        // `update_goal`, after the observation is returned with the old goal: the new one shows
        // from the next step (or a `set_goal`) on.
        if self.options.continuing_task
            && self.options.reset_target
            && reached
            && self.maze.goal_locations().len() > 1
        {
            let achieved = [out.achieved_goal[0], out.achieved_goal[1]];
            while GoalReward::distance(&achieved, &self.goal) <= DISTANCE_THRESHOLD {
                self.goal = self.sample_goal();
            }
        }
        Ok(outcome)
    }
}

impl crate::render::Renderable for AntMazeEnv {
    /// The goal marker is the `target` site at the goal, at half the wall height, as
    /// `update_target_site_pos` places it.
    fn scene(&mut self) -> crate::render::Scene<'_> {
        let site = self.sim.id(ObjectKind::Site, "target").ok();
        let position = [self.goal[0], self.goal[1], self.maze.target_height()];
        crate::render::Scene {
            goal_marker: site.map(|site| (site, position)),
            sim: &mut self.sim,
        }
    }

    /// The whole maze from above at 55 degrees. Gymnasium's default free camera looks at the
    /// median geom from 4 m, which shows only the centre cells (implementation notes).
    fn camera(&self) -> crate::render::FreeCamera {
        let walls = self.maze.wall_rectangles();
        let (x_min, y_min, x_max, y_max) = walls.iter().fold(
            (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), wall| {
                (
                    a.min(wall[0]),
                    b.min(wall[1]),
                    c.max(wall[2]),
                    d.max(wall[3]),
                )
            },
        );
        let span = (x_max - x_min).max(y_max - y_min);
        crate::render::FreeCamera {
            lookat: [(x_min + x_max) / 2.0, (y_min + y_max) / 2.0, 0.0],
            distance: 1.35 * span,
            azimuth: 90.0,
            elevation: -55.0,
        }
    }
}
