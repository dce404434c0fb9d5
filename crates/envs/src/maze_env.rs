//! One maze environment for both robots of Gymnasium-Robotics 1.4.2's mazes: the Ant (AntMaze
//! v5/v4, [`crate::ant_maze`]) and the point mass (PointMaze v3, [`crate::point_maze`]). The maze
//! code is shared as Python shares `envs/maze/maze_v4.py`'s `MazeEnv`: the map and its sampling
//! rules ([`Maze`]), goal and start sampling with position noise, rewards, termination, the
//! `reset_target` goal update and the time limit; only the model, the step and the observation
//! belong to the robot ([`MazeRobot`]).
//!
//! The model is the robot's MJCF with the maze's walls appended ([`Maze::model_xml`]), generated
//! in memory and loaded through a MuJoCo virtual file system. The Python constructor arguments
//! (Gymnasium's env kwargs) are [`MazeTask`]. Nothing is allocated or looked up by name in a
//! step. Comments marked "Faithful" keep Python's order where a natural rewrite would drift.

use crate::assets::AssetDir;
use crate::maze::{Cell, Maze, MazeMap, MazeMapError, MazeSize};
use crate::sim::{ObjectKind, Sim, SimError, new_warning};
use crate::{ant_maze, point_maze};
use dynagoal_core::env::{EpisodeClock, validate_reset};
use dynagoal_core::{
    EnvError, EnvSpec, GoalEnv, GoalObservation, GoalReward, ResetOptions, RewardShape,
    StepOutcome, SuccessBoundary,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Goals and starts are a cell centre plus `U(-r, r) * maze_size_scaling` per axis
/// (`position_noise_range=0.25`).
pub const POSITION_NOISE_RANGE: f64 = 0.25;
/// Success, the sparse reward and termination use `distance <= 0.45` (the docs say 0.5).
pub const DISTANCE_THRESHOLD: f64 = 0.45;
pub const GOAL_DIM: usize = 2;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MazeRewardType {
    /// `1` when the robot is within 0.45 of the goal, else `0` (the registered default).
    Sparse,
    /// `exp(-distance)` (the `...Dense` ids).
    Dense,
}

/// The robot in the maze: it fixes the model, the scaling, the step and the observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MazeRobot {
    /// Gymnasium's Ant (`AntMaze_*-v5`, or `-v4`'s observation).
    Ant(ant_maze::AntMazeVersion),
    /// The 2-DoF force-actuated ball (`PointMaze_*-v3`).
    Point,
}

impl MazeRobot {
    /// `maze_size_scaling`: world units per cell.
    pub fn scaling(self) -> f64 {
        match self {
            MazeRobot::Ant(_) => ant_maze::MAZE_SIZE_SCALING,
            MazeRobot::Point => point_maze::MAZE_SIZE_SCALING,
        }
    }

    /// `maze_height`, unscaled.
    pub fn wall_height(self) -> f64 {
        match self {
            MazeRobot::Ant(_) => ant_maze::MAZE_HEIGHT,
            MazeRobot::Point => point_maze::MAZE_HEIGHT,
        }
    }

    /// `AntMaze_` or `PointMaze_`, the start of every id.
    pub fn id_prefix(self) -> &'static str {
        match self {
            MazeRobot::Ant(_) => "AntMaze_",
            MazeRobot::Point => "PointMaze_",
        }
    }

    fn version(self) -> &'static str {
        match self {
            MazeRobot::Ant(ant_maze::AntMazeVersion::V4) => "v4",
            MazeRobot::Ant(ant_maze::AntMazeVersion::V5) => "v5",
            MazeRobot::Point => "v3",
        }
    }

    /// The `max_episode_steps` the ids of a map size are registered with.
    pub fn registered_episode_steps(self, size: MazeSize) -> usize {
        match (self, size) {
            (MazeRobot::Ant(_), MazeSize::UMaze | MazeSize::Open) => ant_maze::UMAZE_EPISODE_STEPS,
            (MazeRobot::Ant(_), MazeSize::Medium | MazeSize::Large) => {
                ant_maze::LARGE_EPISODE_STEPS
            }
            (MazeRobot::Point, MazeSize::UMaze | MazeSize::Open) => point_maze::UMAZE_EPISODE_STEPS,
            (MazeRobot::Point, MazeSize::Medium) => point_maze::MEDIUM_EPISODE_STEPS,
            (MazeRobot::Point, MazeSize::Large) => point_maze::LARGE_EPISODE_STEPS,
        }
    }

    fn action_dim(self) -> usize {
        match self {
            MazeRobot::Ant(_) => ant_maze::ACTION_DIM,
            MazeRobot::Point => point_maze::ACTION_DIM,
        }
    }

    /// MuJoCo steps per env step as registered.
    pub fn frame_skip(self) -> usize {
        match self {
            MazeRobot::Ant(_) => ant_maze::FRAME_SKIP,
            MazeRobot::Point => point_maze::FRAME_SKIP,
        }
    }
}

/// Everything that defines a maze env: the robot and the `MazeEnv` constructor arguments
/// (Gymnasium's env kwargs), plus the `TimeLimit`. [`MazeTask::registered`] is a registered id's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MazeTask {
    pub robot: MazeRobot,
    /// The registered map's name, used in the id; a custom `maze_map` keeps the id's name, as
    /// `gym.make(id, maze_map=...)` keeps the id.
    pub map_name: String,
    /// `maze_map`, rows from the top (+y) down.
    pub cells: Vec<Vec<Cell>>,
    pub reward_type: MazeRewardType,
    /// `continuing_task` (registered: true): the episode never terminates; when false, it
    /// terminates as soon as the goal is reached.
    pub continuing_task: bool,
    /// `reset_target` (registered: false): with `continuing_task`, a reached goal is replaced
    /// by a new sampled one (at least 0.45 from the robot) after the step that reached it.
    pub reset_target: bool,
    pub max_episode_steps: usize,
    /// Ant-v5's `include_cfrc_ext_in_observation` (registered: true on v5; v4's Ant has no
    /// contact forces in its observation, and the ball none at all).
    pub contact_forces_in_observation: bool,
    /// MuJoCo steps per env step (Ant-v5's `frame_skip`; registered: the robot's).
    pub frame_skip: usize,
    /// dynagoal's extension for the Ant (registered: false): `terminated` once the torso is
    /// upside down ([`ant_maze::is_flipped`]).
    pub terminate_when_flipped: bool,
}

impl MazeTask {
    /// The configuration a registered id builds: the map, the reward, the registered defaults.
    pub fn registered(robot: MazeRobot, map: &MazeMap, reward_type: MazeRewardType) -> Self {
        Self {
            robot,
            map_name: map.name.to_string(),
            cells: map.grid(),
            reward_type,
            continuing_task: true,
            reset_target: false,
            max_episode_steps: robot.registered_episode_steps(map.size),
            contact_forces_in_observation: robot == MazeRobot::Ant(ant_maze::AntMazeVersion::V5),
            frame_skip: robot.frame_skip(),
            terminate_when_flipped: false,
        }
    }

    /// Observation values: the robot's layout, without the Ant's contact forces unless they
    /// are included.
    fn observation_dim(&self) -> usize {
        match self.robot {
            MazeRobot::Ant(_) if self.contact_forces_in_observation => {
                ant_maze::layout::CONTACT_FORCES.end
            }
            MazeRobot::Ant(_) => ant_maze::layout::QVEL.end,
            MazeRobot::Point => point_maze::layout::QVEL.end,
        }
    }

    /// The Gymnasium id, e.g. `AntMaze_UMazeDense-v5` or `PointMaze_Medium_Diverse_G-v3`.
    pub fn id(&self) -> String {
        let suffix = match self.reward_type {
            MazeRewardType::Sparse => "",
            MazeRewardType::Dense => "Dense",
        };
        format!(
            "{}{}{suffix}-{}",
            self.robot.id_prefix(),
            self.map_name,
            self.robot.version()
        )
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MazeError {
    #[error("set_state takes (qpos, qvel) of lengths {expected:?}, got {given:?}")]
    StateLength {
        expected: (usize, usize),
        given: (usize, usize),
    },
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Map(#[from] MazeMapError),
    #[error("{0}")]
    Assets(String),
    #[error(
        "cannot read the robot model {path}: {source}; rerun scripts/setup.sh to fetch it again"
    )]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "the robot model {path} has no single </worldbody> to append the maze to; rerun \
         scripts/setup.sh to fetch it again"
    )]
    NoWorldbody { path: String },
    #[error(
        "the {robot} model has {got} {what}, the fetched one has {expected}; rerun \
         scripts/setup.sh to fetch it again"
    )]
    UnexpectedModel {
        robot: &'static str,
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

pub struct MazeEnv {
    task: MazeTask,
    maze: Maze,
    spec: EnvSpec,
    /// The spec's reward, kept unwrapped for the step.
    reward: GoalReward,
    sim: Sim,
    /// `init_qpos` before the start xy is written: the model's `qpos0`.
    initial_qpos: Vec<f64>,
    goal: [f64; 2],
    rng: ChaCha8Rng,
    clock: EpisodeClock,
}

impl MazeEnv {
    pub fn new(task: MazeTask, assets: &AssetDir) -> Result<Self, MazeError> {
        let robot = task.robot;
        let (path, robot_name) = match robot {
            MazeRobot::Ant(_) => (assets.ant_model(), "Ant"),
            MazeRobot::Point => (assets.point_model(), "PointMaze ball"),
        };
        let path = path.map_err(MazeError::Assets)?;
        let robot_xml = std::fs::read_to_string(&path).map_err(|source| MazeError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let maze = Maze::new(task.cells.clone(), robot.scaling(), robot.wall_height())?;
        let xml = maze
            .model_xml(&robot_xml)
            .ok_or_else(|| MazeError::NoWorldbody {
                path: path.display().to_string(),
            })?;
        let sim = Sim::load_xml_string(&format!("{}.xml", task.id()), &xml)?;
        let expected_model = match robot {
            MazeRobot::Ant(_) => [
                ("qpos values", ant_maze::QPOS_DIM, sim.nq()),
                ("velocities", ant_maze::QVEL_DIM, sim.nv()),
                ("actuators", ant_maze::ACTION_DIM, sim.nu()),
                ("bodies", ant_maze::BODY_COUNT, sim.nbody()),
            ],
            MazeRobot::Point => [
                ("qpos values", point_maze::QPOS_DIM, sim.nq()),
                ("velocities", point_maze::QPOS_DIM, sim.nv()),
                ("actuators", point_maze::ACTION_DIM, sim.nu()),
                ("bodies", 2, sim.nbody()),
            ],
        };
        // The achieved goal is `qpos[0..2]`: the torso's free joint, or the ball's x and y slides.
        let position_joints: &[(&str, usize)] = match robot {
            MazeRobot::Ant(_) => &[("root", 0)],
            MazeRobot::Point => &[("ball_x", 0), ("ball_y", 1)],
        };
        for (what, expected, got) in expected_model {
            if got != expected {
                return Err(MazeError::UnexpectedModel {
                    robot: robot_name,
                    what,
                    expected,
                    got,
                });
            }
        }
        for &(joint, address) in position_joints {
            let id = sim.id(ObjectKind::Joint, joint)?;
            if sim.jnt_qposadr(id) != address {
                return Err(MazeError::UnexpectedModel {
                    robot: robot_name,
                    what: "as a position joint's qpos address",
                    expected: address,
                    got: sim.jnt_qposadr(id),
                });
            }
        }
        let reward = GoalReward {
            shape: match task.reward_type {
                MazeRewardType::Sparse => RewardShape::SparseZeroOne,
                MazeRewardType::Dense => RewardShape::DenseExpNegativeDistance,
            },
            threshold: DISTANCE_THRESHOLD,
            success_boundary: SuccessBoundary::Inclusive,
        };
        let spec = EnvSpec {
            id: task.id(),
            observation_dim: task.observation_dim(),
            goal_dim: GOAL_DIM,
            action_dim: robot.action_dim(),
            action_low: -1.0,
            action_high: 1.0,
            max_episode_steps: task.max_episode_steps,
            dt: task.frame_skip as f64 * sim.timestep(),
            reward: Some(reward),
            can_terminate: !task.continuing_task,
            can_terminate_without_success: task.terminate_when_flipped,
            // The torso's xy is the achieved goal, not part of the Ant's observation; the ball's
            // observation starts with it.
            effector_position: match robot {
                MazeRobot::Ant(_) => None,
                MazeRobot::Point => Some(point_maze::layout::QPOS),
            },
        };
        Ok(Self {
            clock: EpisodeClock::new(task.max_episode_steps),
            task,
            maze,
            spec,
            reward,
            initial_qpos: sim.qpos().to_vec(),
            sim,
            goal: [0.0; 2],
            rng: ChaCha8Rng::seed_from_u64(0),
        })
    }

    pub fn task(&self) -> &MazeTask {
        &self.task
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

    /// Gymnasium's `MujocoEnv.set_state`: replaces the MuJoCo state and runs `mj_forward`, for
    /// tests and debugging that need a state no reset draws (an Ant on its back). The episode's
    /// clock and goal are kept.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), MazeError> {
        let expected = (self.sim.qpos().len(), self.sim.qvel().len());
        if (qpos.len(), qvel.len()) != expected {
            return Err(MazeError::StateLength {
                expected,
                given: (qpos.len(), qvel.len()),
            });
        }
        self.sim.qpos_mut().copy_from_slice(qpos);
        self.sim.qvel_mut().copy_from_slice(qvel);
        self.sim.forward();
        Ok(())
    }

    /// `add_xy_position_noise`: x noise first, then y.
    fn add_position_noise(&mut self, mut xy: [f64; 2]) -> [f64; 2] {
        let scaling = self.task.robot.scaling();
        for value in &mut xy {
            *value += self
                .rng
                .random_range(-POSITION_NOISE_RANGE..POSITION_NOISE_RANGE)
                * scaling;
        }
        xy
    }

    /// `generate_target_goal` plus noise.
    fn sample_goal(&mut self) -> [f64; 2] {
        let locations = self.maze.goal_locations();
        let cell = locations[self.rng.random_range(0..locations.len())];
        self.add_position_noise(cell)
    }

    /// `generate_reset_pos` plus noise: a reset cell whose centre is more than half a cell from
    /// the (noisy) goal, by rejection as Python does. Python loops forever when no reset cell is
    /// that far; [`Maze::new`] refuses maps where a sampled goal allows that, and for an explicit
    /// goal next to a single-reset-cell map's start we draw from all reset cells instead.
    fn sample_start(&mut self) -> [f64; 2] {
        let goal = self.goal;
        let min_distance = 0.5 * self.task.robot.scaling();
        let far = |cell: &[f64; 2]| GoalReward::distance(cell, &goal) > min_distance;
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
        match self.task.robot {
            MazeRobot::Ant(_) => {
                use ant_maze::layout;
                obs[layout::QPOS].copy_from_slice(&qpos[2..]);
                obs[layout::QVEL].copy_from_slice(qvel);
                if self.task.contact_forces_in_observation {
                    let (low, high) = ant_maze::CONTACT_FORCE_RANGE;
                    // Faithful: `cfrc_ext` as last computed; after a reset that is
                    // mj_resetData's zeros (Python's reset runs only mj_forward, which does not
                    // fill it).
                    let forces = &self.sim.cfrc_ext()[6..];
                    for (o, &f) in obs[layout::CONTACT_FORCES].iter_mut().zip(forces) {
                        *o = f.clamp(low, high);
                    }
                }
            }
            MazeRobot::Point => {
                use point_maze::layout;
                obs[layout::QPOS].copy_from_slice(qpos);
                obs[layout::QVEL].copy_from_slice(qvel);
            }
        }
        out.achieved_goal.copy_from_slice(&qpos[..2]);
        out.desired_goal.copy_from_slice(&self.goal);
    }

    /// Whether the episode ends because the Ant lies on its back (only with
    /// `terminate_when_flipped`; the point mass cannot flip).
    fn flipped(&self) -> bool {
        self.task.terminate_when_flipped
            && matches!(self.task.robot, MazeRobot::Ant(_))
            && ant_maze::is_flipped(self.sim.qpos())
    }

    /// The robot's part of a step: controls, simulation, derived quantities.
    fn simulate(&mut self, action: &[f32]) {
        let (low, high) = (self.spec.action_low, self.spec.action_high);
        match self.task.robot {
            MazeRobot::Ant(_) => {
                // `do_simulation`: Python writes the raw action into ctrl and MuJoCo clamps it
                // to the motors' ctrlrange [-1, 1] when computing forces; clipping first gives
                // the same forces.
                for (ctrl, &a) in self.sim.ctrl_mut().iter_mut().zip(action) {
                    *ctrl = f64::from(a.clamp(low, high));
                }
            }
            MazeRobot::Point => {
                // Faithful: `PointEnv.step` clips the action, then `_clip_velocity` clips qvel
                // and runs `set_state`, whose `mj_forward` recomputes everything from the
                // clipped velocity before the controls are written.
                let limit = point_maze::VELOCITY_LIMIT;
                for v in self.sim.qvel_mut() {
                    *v = v.clamp(-limit, limit);
                }
                self.sim.forward();
                for (ctrl, &a) in self.sim.ctrl_mut().iter_mut().zip(action) {
                    *ctrl = f64::from(a.clamp(low, high));
                }
            }
        }
        for _ in 0..self.task.frame_skip {
            self.sim.step();
        }
        // Faithful: `_step_mujoco_simulation` fills cfrc_ext once, after the last substep.
        self.sim.rne_post_constraint();
    }
}

impl GoalEnv for MazeEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// `MazeEnv.reset` then the robot's reset: goal (cell + noise), start (cell + noise), then
    /// `mj_resetData`, `qpos = init_qpos` with the start xy, `qvel = 0`, `mj_forward`.
    /// `options.goal` replaces the sampled goal, `options.initial_xy` the robot's sampled xy.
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
        self.clock.start();
        self.write_observation(out);
        Ok(())
    }

    /// Replaces the goal. Python would also move the `target` site (`update_target_site_pos`);
    /// that site is drawn only, it has no effect on the physics or the observation, so it stays.
    fn set_goal(&mut self, goal: &[f64], out: &mut GoalObservation) -> Result<(), EnvError> {
        self.clock.check_set_goal(&self.spec, goal)?;
        self.goal = [goal[0], goal[1]];
        out.desired_goal.copy_from_slice(&self.goal);
        Ok(())
    }

    fn step(&mut self, action: &[f32], out: &mut GoalObservation) -> Result<StepOutcome, EnvError> {
        self.clock.check_step(&self.spec, action)?;
        let warnings_before = self.sim.warning_counts();
        self.simulate(action);
        let warning = new_warning(&warnings_before, &self.sim.warning_counts());

        let truncated = self.clock.tick();
        self.write_observation(out);
        let distance = GoalReward::distance(&out.achieved_goal, &out.desired_goal);
        let reached = self.reward.success_from_distance(distance);
        let outcome = StepOutcome {
            reward: self.reward.reward_from_distance(distance),
            terminated: (!self.task.continuing_task && reached) || self.flipped(),
            truncated,
            is_success: reached,
            warning,
        };
        // `update_goal`, after the observation is returned with the old goal: the new one shows
        // from the next step (or a `set_goal`) on.
        if self.task.continuing_task
            && self.task.reset_target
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

impl crate::render::Renderable for MazeEnv {
    /// The goal marker is the `target` site at the goal, at half the scaled wall height, as
    /// `update_target_site_pos` places it (the same for the Ant and the point mass).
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
            |(x_min, y_min, x_max, y_max), wall| {
                (
                    x_min.min(wall[0]),
                    y_min.min(wall[1]),
                    x_max.max(wall[2]),
                    y_max.max(wall[3]),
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
