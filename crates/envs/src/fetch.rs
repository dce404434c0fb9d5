//! The Gymnasium-Robotics Fetch tasks (v4), ported step for step from gymnasium-robotics 1.4.2
//! (`envs/fetch/fetch_env.py`, `envs/robot_env.py`, `utils/mujoco_utils.py`).
//!
//! Tasks are data ([`FetchTask`]); one [`FetchEnv`] runs them all. Every MuJoCo id is resolved at
//! construction and every buffer is preallocated, so a step allocates nothing and looks nothing
//! up by name. The order of operations in `step` is the Python one; see the comments marked
//! "faithful" for the places where a natural Rust rewrite would drift from the reference.

use crate::assets::AssetDir;
use crate::sim::{ObjectKind, Sim, SimError, new_warning};
use dynagoal_core::env::{EpisodeClock, validate_reset};
use dynagoal_core::{
    EnvError, EnvSpec, GoalEnv, GoalObservation, GoalReward, ResetOptions, RewardShape,
    StepOutcome, SuccessBoundary,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Maximum mocap displacement per step and action unit (`pos_ctrl *= 0.05`).
pub const POSITION_ACTION_SCALE: f32 = 0.05;
/// MuJoCo substeps per env step (`n_substeps`).
pub const SUBSTEPS: usize = 20;
pub const MAX_EPISODE_STEPS: usize = 50;
pub const DISTANCE_THRESHOLD: f64 = 0.05;
/// Fixed end-effector orientation, added (not composed) to the mocap quaternion every step.
pub const GRIPPER_ROTATION: [f64; 4] = [1.0, 0.0, 1.0, 0.0];
/// Mocap offset from the grip site at set-up, before `gripper_extra_height`.
pub const MOCAP_SETUP_OFFSET: [f64; 3] = [-0.498, 0.005, -0.431];
/// Set-up settles the arm with this many env steps of `SUBSTEPS` each.
pub const SETUP_SETTLE_STEPS: usize = 10;
/// Sampled objects start at least this far (xy) from the gripper.
pub const MIN_OBJECT_GRIPPER_DISTANCE: f64 = 0.1;
/// Height range added to in-the-air targets (PickAndPlace), drawn with probability 1/2.
pub const TARGET_AIR_HEIGHT: f64 = 0.45;
pub const ACTION_DIM: usize = 4;
pub const GOAL_DIM: usize = 3;

/// One Fetch task, as the keyword arguments its Python class passes to `MujocoFetchEnv`.
#[derive(Clone, Debug, PartialEq)]
pub struct FetchTask {
    /// Gymnasium name stem, e.g. `FetchPush`.
    pub name: &'static str,
    /// Model file under `assets/fetch/`.
    pub model_file: &'static str,
    pub has_object: bool,
    pub block_gripper: bool,
    pub gripper_extra_height: f64,
    pub target_in_the_air: bool,
    pub target_offset: [f64; 3],
    pub object_range: f64,
    pub target_range: f64,
    /// `robot0:slide0` initial qpos (the others are shared).
    pub initial_slide0: f64,
    /// `object0:joint` initial qpos, for tasks with an object.
    pub initial_object_qpos: [f64; 7],
}

const INITIAL_SLIDE1: f64 = 0.48;
const INITIAL_SLIDE2: f64 = 0.0;
const TABLE_OBJECT_QPOS: [f64; 7] = [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0];

pub const REACH: FetchTask = FetchTask {
    name: "FetchReach",
    model_file: "reach.xml",
    has_object: false,
    block_gripper: true,
    gripper_extra_height: 0.2,
    target_in_the_air: true,
    target_offset: [0.0; 3],
    object_range: 0.15,
    target_range: 0.15,
    initial_slide0: 0.4049,
    initial_object_qpos: TABLE_OBJECT_QPOS,
};

pub const PUSH: FetchTask = FetchTask {
    name: "FetchPush",
    model_file: "push.xml",
    has_object: true,
    block_gripper: true,
    gripper_extra_height: 0.0,
    target_in_the_air: false,
    target_offset: [0.0; 3],
    object_range: 0.15,
    target_range: 0.15,
    initial_slide0: 0.405,
    initial_object_qpos: TABLE_OBJECT_QPOS,
};

pub const PICK_AND_PLACE: FetchTask = FetchTask {
    name: "FetchPickAndPlace",
    model_file: "pick_and_place.xml",
    has_object: true,
    block_gripper: false,
    gripper_extra_height: 0.2,
    target_in_the_air: true,
    target_offset: [0.0; 3],
    object_range: 0.15,
    target_range: 0.15,
    initial_slide0: 0.405,
    initial_object_qpos: TABLE_OBJECT_QPOS,
};

pub const SLIDE: FetchTask = FetchTask {
    name: "FetchSlide",
    model_file: "slide.xml",
    has_object: true,
    block_gripper: true,
    gripper_extra_height: -0.02,
    target_in_the_air: false,
    target_offset: [0.4, 0.0, 0.0],
    object_range: 0.1,
    target_range: 0.3,
    initial_slide0: 0.05,
    initial_object_qpos: [1.7, 1.1, 0.41, 1.0, 0.0, 0.0, 0.0],
};

pub const TASKS: [&FetchTask; 4] = [&REACH, &PUSH, &PICK_AND_PLACE, &SLIDE];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FetchRewardType {
    Sparse,
    Dense,
}

impl FetchTask {
    pub fn observation_dim(&self) -> usize {
        if self.has_object { 25 } else { 10 }
    }

    pub fn id(&self, reward_type: FetchRewardType) -> String {
        match reward_type {
            FetchRewardType::Sparse => format!("{}-v4", self.name),
            FetchRewardType::Dense => format!("{}Dense-v4", self.name),
        }
    }
}

/// Named pieces of a Fetch observation, in the one flatten order Gymnasium-Robotics uses.
/// Reach keeps only `GRIP_POS`, `GRIPPER_STATE`, `GRIP_VELP`, `GRIPPER_VEL`.
pub mod layout {
    use std::ops::Range;
    pub const GRIP_POS: Range<usize> = 0..3;
    pub const OBJECT_POS: Range<usize> = 3..6;
    pub const OBJECT_REL_POS: Range<usize> = 6..9;
    pub const GRIPPER_STATE: Range<usize> = 9..11;
    pub const OBJECT_ROT: Range<usize> = 11..14;
    pub const OBJECT_VELP: Range<usize> = 14..17;
    pub const OBJECT_VELR: Range<usize> = 17..20;
    pub const GRIP_VELP: Range<usize> = 20..23;
    pub const GRIPPER_VEL: Range<usize> = 23..25;
    pub const REACH_GRIP_POS: Range<usize> = 0..3;
    pub const REACH_GRIPPER_STATE: Range<usize> = 3..5;
    pub const REACH_GRIP_VELP: Range<usize> = 5..8;
    pub const REACH_GRIPPER_VEL: Range<usize> = 8..10;
}

#[derive(Debug, thiserror::Error)]
pub enum FetchError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("{0}")]
    Assets(String),
}

/// Ids and addresses resolved once at construction.
struct Handles {
    grip_site: usize,
    object_site: Option<usize>,
    object_qpos: Option<usize>,
    /// qpos and qvel addresses of the last two `robot*` joints (the fingers, r then l).
    finger_qpos: [usize; 2],
    finger_qvel: [usize; 2],
    /// For every weld: (mocap index, body it follows).
    welds: Vec<(usize, usize)>,
    /// For every actuator: `Some(qpos address)` for position actuators (biastype != 0).
    actuator_position_qpos: Vec<Option<usize>>,
}

struct InitialState {
    time: f64,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    gripper_xpos: [f64; 3],
    /// z of the object site after set-up (`height_offset`).
    height_offset: f64,
}

pub struct FetchEnv {
    task: FetchTask,
    spec: EnvSpec,
    /// The spec's reward, kept unwrapped for the step.
    reward: GoalReward,
    sim: Sim,
    handles: Handles,
    initial: InitialState,
    goal: [f64; 3],
    rng: ChaCha8Rng,
    clock: EpisodeClock,
    /// Preallocated Jacobians, 3 x nv each.
    jacp: Vec<f64>,
    jacr: Vec<f64>,
}

impl FetchEnv {
    pub fn new(
        task: &FetchTask,
        reward_type: FetchRewardType,
        assets: &AssetDir,
    ) -> Result<Self, FetchError> {
        let model_path = assets
            .fetch_model(task.model_file)
            .map_err(FetchError::Assets)?;
        let mut sim = Sim::load_xml(&model_path)?;
        let handles = resolve_handles(&sim, task)?;
        let nv = sim.nv();

        // Set-up, in `_env_setup`'s order.
        for (name, value) in [
            ("robot0:slide0", task.initial_slide0),
            ("robot0:slide1", INITIAL_SLIDE1),
            ("robot0:slide2", INITIAL_SLIDE2),
        ] {
            let address = sim.jnt_qposadr(sim.id(ObjectKind::Joint, name)?);
            sim.qpos_mut()[address] = value;
        }
        if let Some(address) = handles.object_qpos {
            sim.qpos_mut()[address..address + 7].copy_from_slice(&task.initial_object_qpos);
        }
        sim.reset_weld_poses();
        sim.forward();
        sim.forward();
        let grip = sim.site_xpos(handles.grip_site);
        // Faithful: Python folds the extra height into the offset array before adding the site.
        let mut offset = MOCAP_SETUP_OFFSET;
        offset[2] += task.gripper_extra_height;
        let target: [f64; 3] = std::array::from_fn(|i| offset[i] + grip[i]);
        let (mocap, _) = handles.welds[0];
        sim.mocap_pos_mut()[3 * mocap..3 * mocap + 3].copy_from_slice(&target);
        sim.mocap_quat_mut()[4 * mocap..4 * mocap + 4].copy_from_slice(&GRIPPER_ROTATION);
        for _ in 0..SETUP_SETTLE_STEPS * SUBSTEPS {
            sim.step();
        }
        let gripper_xpos = sim.site_xpos(handles.grip_site);
        let height_offset = handles
            .object_site
            .map_or(0.0, |site| sim.site_xpos(site)[2]);
        let initial = InitialState {
            time: sim.time(),
            qpos: sim.qpos().to_vec(),
            qvel: sim.qvel().to_vec(),
            gripper_xpos,
            height_offset,
        };

        let reward = GoalReward {
            shape: match reward_type {
                FetchRewardType::Sparse => RewardShape::SparseNegative,
                FetchRewardType::Dense => RewardShape::DenseNegativeDistance,
            },
            threshold: DISTANCE_THRESHOLD,
            success_boundary: SuccessBoundary::Exclusive,
        };
        let spec = EnvSpec {
            id: task.id(reward_type),
            observation_dim: task.observation_dim(),
            goal_dim: GOAL_DIM,
            action_dim: ACTION_DIM,
            action_low: -1.0,
            action_high: 1.0,
            max_episode_steps: MAX_EPISODE_STEPS,
            dt: SUBSTEPS as f64 * sim.timestep(),
            reward: Some(reward),
            can_terminate: false,
            can_terminate_without_success: false,
            effector_position: Some(layout::GRIP_POS),
        };
        Ok(Self {
            task: task.clone(),
            spec,
            reward,
            sim,
            handles,
            initial,
            goal: [0.0; 3],
            rng: ChaCha8Rng::seed_from_u64(0),
            clock: EpisodeClock::new(MAX_EPISODE_STEPS),
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
        })
    }

    /// The env with another time limit (Gymnasium's `max_episode_steps` keyword).
    pub fn with_max_episode_steps(mut self, steps: usize) -> Self {
        self.spec.max_episode_steps = steps;
        self.clock = EpisodeClock::new(steps);
        self
    }

    pub fn task(&self) -> &FetchTask {
        &self.task
    }

    /// The grip site's position after set-up, the centre of goal sampling.
    pub fn initial_gripper_xpos(&self) -> [f64; 3] {
        self.initial.gripper_xpos
    }

    /// Full MuJoCo state, for golden tests and debugging.
    pub fn qpos(&self) -> &[f64] {
        self.sim.qpos()
    }
    pub fn qvel(&self) -> &[f64] {
        self.sim.qvel()
    }

    fn sample_object_xy(&mut self) -> [f64; 2] {
        let [gx, gy, _] = self.initial.gripper_xpos;
        let range = self.task.object_range;
        loop {
            let x = gx + self.rng.random_range(-range..range);
            let y = gy + self.rng.random_range(-range..range);
            if ((x - gx).powi(2) + (y - gy).powi(2)).sqrt() >= MIN_OBJECT_GRIPPER_DISTANCE {
                return [x, y];
            }
        }
    }

    fn sample_goal(&mut self) -> [f64; 3] {
        let range = self.task.target_range;
        let mut goal = self.initial.gripper_xpos;
        for value in &mut goal {
            *value += self.rng.random_range(-range..range);
        }
        if self.task.has_object {
            for (value, offset) in goal.iter_mut().zip(self.task.target_offset) {
                *value += offset;
            }
            goal[2] = self.initial.height_offset;
            if self.task.target_in_the_air && self.rng.random::<f64>() < 0.5 {
                goal[2] += self.rng.random_range(0.0..TARGET_AIR_HEIGHT);
            }
        }
        goal
    }

    fn velocity(&self, jacobian: &[f64]) -> [f64; 3] {
        let qvel = self.sim.qvel();
        let nv = qvel.len();
        let dt = self.spec.dt;
        std::array::from_fn(|row| {
            let dot: f64 = jacobian[row * nv..(row + 1) * nv]
                .iter()
                .zip(qvel)
                .map(|(j, v)| j * v)
                .sum();
            dot * dt
        })
    }

    fn write_observation(&mut self, out: &mut GoalObservation) {
        let dt = self.spec.dt;
        let grip_pos = self.sim.site_xpos(self.handles.grip_site);
        self.sim
            .jac_site(self.handles.grip_site, &mut self.jacp, &mut self.jacr);
        let grip_velp = self.velocity(&self.jacp);
        let qpos = self.sim.qpos();
        let qvel = self.sim.qvel();
        let [r, l] = self.handles.finger_qpos;
        let gripper_state = [qpos[r], qpos[l]];
        let [vr, vl] = self.handles.finger_qvel;
        let gripper_vel = [qvel[vr] * dt, qvel[vl] * dt];

        out.observation.resize(self.spec.observation_dim, 0.0);
        out.achieved_goal.resize(GOAL_DIM, 0.0);
        out.desired_goal.resize(GOAL_DIM, 0.0);
        let obs = &mut out.observation;
        match self.handles.object_site {
            None => {
                obs[layout::REACH_GRIP_POS].copy_from_slice(&grip_pos);
                obs[layout::REACH_GRIPPER_STATE].copy_from_slice(&gripper_state);
                obs[layout::REACH_GRIP_VELP].copy_from_slice(&grip_velp);
                obs[layout::REACH_GRIPPER_VEL].copy_from_slice(&gripper_vel);
                out.achieved_goal.copy_from_slice(&grip_pos);
            }
            Some(site) => {
                let object_pos = self.sim.site_xpos(site);
                let object_rot = mat2euler(&self.sim.site_xmat(site));
                self.sim.jac_site(site, &mut self.jacp, &mut self.jacr);
                let mut object_velp = self.velocity(&self.jacp);
                let object_velr = self.velocity(&self.jacr);
                let mut object_rel_pos = [0.0; 3];
                for i in 0..3 {
                    object_rel_pos[i] = object_pos[i] - grip_pos[i];
                    object_velp[i] -= grip_velp[i];
                }
                obs[layout::GRIP_POS].copy_from_slice(&grip_pos);
                obs[layout::OBJECT_POS].copy_from_slice(&object_pos);
                obs[layout::OBJECT_REL_POS].copy_from_slice(&object_rel_pos);
                obs[layout::GRIPPER_STATE].copy_from_slice(&gripper_state);
                obs[layout::OBJECT_ROT].copy_from_slice(&object_rot);
                obs[layout::OBJECT_VELP].copy_from_slice(&object_velp);
                obs[layout::OBJECT_VELR].copy_from_slice(&object_velr);
                obs[layout::GRIP_VELP].copy_from_slice(&grip_velp);
                obs[layout::GRIPPER_VEL].copy_from_slice(&gripper_vel);
                out.achieved_goal.copy_from_slice(&object_pos);
            }
        }
        out.desired_goal.copy_from_slice(&self.goal);
    }
}

fn resolve_handles(sim: &Sim, task: &FetchTask) -> Result<Handles, FetchError> {
    let grip_site = sim.id(ObjectKind::Site, "robot0:grip")?;
    let (object_site, object_qpos) = if task.has_object {
        let joint = sim.id(ObjectKind::Joint, "object0:joint")?;
        (
            Some(sim.id(ObjectKind::Site, "object0")?),
            Some(sim.jnt_qposadr(joint)),
        )
    } else {
        (None, None)
    };
    // Faithful: `robot_get_obs` keeps the joints whose names start with "robot" and the
    // observation takes the last two of them, whatever they are called.
    let robot_joints: Vec<usize> = (0..sim.njnt())
        .filter(|&j| {
            sim.name(ObjectKind::Joint, j)
                .is_some_and(|name| name.starts_with("robot"))
        })
        .collect();
    let [.., r, l] = robot_joints[..] else {
        return Err(FetchError::Sim(SimError::MissingName {
            kind: "joint",
            name: "robot* (two fingers)".into(),
        }));
    };
    let mut welds = Vec::new();
    for (body1, body2) in sim.weld_bodies() {
        let (mocap, body) = match sim.body_mocapid(body1) {
            Some(mocap) => (mocap, body2),
            None => match sim.body_mocapid(body2) {
                Some(mocap) => (mocap, body1),
                None => continue,
            },
        };
        welds.push((mocap, body));
    }
    if welds.is_empty() {
        return Err(FetchError::Sim(SimError::MissingName {
            kind: "mocap weld",
            name: "robot0:mocap".into(),
        }));
    }
    let actuator_position_qpos = (0..sim.nu())
        .map(|i| (sim.actuator_biastype(i) != 0).then(|| sim.jnt_qposadr(sim.actuator_joint(i))))
        .collect();
    Ok(Handles {
        grip_site,
        object_site,
        object_qpos,
        finger_qpos: [sim.jnt_qposadr(r), sim.jnt_qposadr(l)],
        finger_qvel: [sim.jnt_dofadr(r), sim.jnt_dofadr(l)],
        welds,
        actuator_position_qpos,
    })
}

impl GoalEnv for FetchEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, options: &ResetOptions, out: &mut GoalObservation) -> Result<(), EnvError> {
        validate_reset(&self.spec, options)?;
        if options.initial_xy.is_some() && !self.task.has_object {
            return Err(EnvError::NoInitialPosition {
                env_id: self.spec.id.clone(),
            });
        }
        if let Some(seed) = options.seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        // `_reset_sim`: clear warm-start and control buffers, restore the set-up snapshot.
        self.sim.reset_data();
        self.sim.set_time(self.initial.time);
        self.sim.qpos_mut().copy_from_slice(&self.initial.qpos);
        self.sim.qvel_mut().copy_from_slice(&self.initial.qvel);
        if let Some(address) = self.handles.object_qpos {
            let xy = match options.initial_xy {
                Some(xy) => xy,
                None => self.sample_object_xy(),
            };
            self.sim.qpos_mut()[address..address + 2].copy_from_slice(&xy);
        }
        self.sim.forward();
        self.goal = match &options.goal {
            Some(goal) => [goal[0], goal[1], goal[2]],
            None => self.sample_goal(),
        };
        self.clock.start();
        self.write_observation(out);
        Ok(())
    }

    fn set_goal(&mut self, goal: &[f64], out: &mut GoalObservation) -> Result<(), EnvError> {
        self.clock.check_set_goal(&self.spec, goal)?;
        self.goal = [goal[0], goal[1], goal[2]];
        out.desired_goal.copy_from_slice(&self.goal);
        Ok(())
    }

    fn step(&mut self, action: &[f32], out: &mut GoalObservation) -> Result<StepOutcome, EnvError> {
        self.clock.check_step(&self.spec, action)?;
        let action: [f32; ACTION_DIM] =
            std::array::from_fn(|i| action[i].clamp(self.spec.action_low, self.spec.action_high));
        // Faithful: Python scales the float32 action in float32, then widens to float64.
        let position_delta: [f64; 3] =
            std::array::from_fn(|i| f64::from(action[i] * POSITION_ACTION_SCALE));
        let gripper = if self.task.block_gripper {
            0.0
        } else {
            f64::from(action[3])
        };

        // `ctrl_set_action`: the two gripper values go to the actuators in order.
        for (i, position_qpos) in self
            .handles
            .actuator_position_qpos
            .iter()
            .enumerate()
            .take(2)
        {
            let target = match position_qpos {
                None => gripper,
                Some(address) => self.sim.qpos()[*address] + gripper,
            };
            self.sim.ctrl_mut()[i] = target;
        }
        // `mocap_set_action`: snap each mocap to its welded body, then displace it.
        for &(mocap, body) in &self.handles.welds {
            let xpos = self.sim.body_xpos(body);
            let xquat = self.sim.body_xquat(body);
            let pos = &mut self.sim.mocap_pos_mut()[3 * mocap..3 * mocap + 3];
            for i in 0..3 {
                pos[i] = xpos[i] + position_delta[i];
            }
            let quat = &mut self.sim.mocap_quat_mut()[4 * mocap..4 * mocap + 4];
            for i in 0..4 {
                // Faithful: the quaternion is added, not composed, and not normalised.
                quat[i] = xquat[i] + GRIPPER_ROTATION[i];
            }
        }

        let warnings_before = self.sim.warning_counts();
        for _ in 0..SUBSTEPS {
            self.sim.step();
        }
        if self.task.block_gripper {
            let [r, l] = self.handles.finger_qpos;
            self.sim.qpos_mut()[l] = 0.0;
            self.sim.qpos_mut()[r] = 0.0;
            self.sim.forward();
        }
        let warning = new_warning(&warnings_before, &self.sim.warning_counts());

        let truncated = self.clock.tick();
        self.write_observation(out);
        let distance = GoalReward::distance(&out.achieved_goal, &out.desired_goal);
        Ok(StepOutcome {
            reward: self.reward.reward_from_distance(distance),
            terminated: false,
            truncated,
            is_success: self.reward.success_from_distance(distance),
            warning,
        })
    }
}

/// `rotations.mat2euler` for one row-major 3x3 matrix.
pub fn mat2euler(mat: &[f64; 9]) -> [f64; 3] {
    let at = |row: usize, col: usize| mat[3 * row + col];
    let eps4 = f64::EPSILON * 4.0;
    let cy = (at(2, 2) * at(2, 2) + at(1, 2) * at(1, 2)).sqrt();
    if cy > eps4 {
        [
            -at(1, 2).atan2(at(2, 2)),
            -(-at(0, 2)).atan2(cy),
            -at(0, 1).atan2(at(0, 0)),
        ]
    } else {
        [0.0, -(-at(0, 2)).atan2(cy), -(-at(1, 0)).atan2(at(1, 1))]
    }
}

/// Gymnasium-Robotics' `DEFAULT_CAMERA_CONFIG` for the Fetch tasks.
pub const FETCH_CAMERA: crate::render::FreeCamera = crate::render::FreeCamera {
    lookat: [1.3, 0.75, 0.55],
    distance: 2.5,
    azimuth: 132.0,
    elevation: -14.0,
};

impl crate::render::Renderable for FetchEnv {
    /// The goal marker is the `target0` site at the goal, as `_render_callback` places it.
    fn scene(&mut self) -> crate::render::Scene<'_> {
        let site = self.sim.id(ObjectKind::Site, "target0").ok();
        crate::render::Scene {
            goal_marker: site.map(|site| (site, self.goal)),
            sim: &mut self.sim,
        }
    }

    fn camera(&self) -> crate::render::FreeCamera {
        FETCH_CAMERA
    }
}
