//! A saved policy (`dynagoal.load_policy`): learn's `Policy`, acting on rows of observations
//! and goals. The Python part gives it stable-baselines3's `predict` shapes.

use dynagoal_core::GoalObservation;
use dynagoal_learn::evaluation::reset_seeds;
use dynagoal_learn::policy::{Exploration, ExplorationNoise, Policy as SavedPolicy, PolicyInput};
use dynagoal_learn::tensor_file::Integrity;
use dynagoal_learn::train::POLICY_FILE;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Mutex;

#[pyclass(module = "dynagoal._dynagoal", frozen)]
pub struct Policy {
    policy: SavedPolicy,
    #[pyo3(get)]
    env_id: String,
    #[pyo3(get)]
    path: PathBuf,
    /// Whether the file carries checksums (files from before them cannot be verified).
    #[pyo3(get)]
    verified: bool,
    /// The stream stochastic actions draw from.
    rng: Mutex<ChaCha8Rng>,
}

#[pymethods]
impl Policy {
    /// The policy of a run directory (its `policy.safetensors`, checked against the run's env)
    /// or of a policy file; `seed` starts the stream of stochastic actions.
    #[new]
    #[pyo3(signature = (path, seed=0))]
    fn new(path: PathBuf, seed: u64) -> PyResult<Self> {
        let os_error = |error: &(dyn std::error::Error + 'static)| {
            PyOSError::new_err(dynagoal_run::error_message(error))
        };
        let (policy, env_id, integrity, file) = if path.is_dir() {
            let (resolved, _) =
                dynagoal_run::read_resolved(&path).map_err(|error| os_error(&error))?;
            let file = path.join(POLICY_FILE);
            let (policy, integrity) =
                SavedPolicy::load(&file, &resolved.env_id).map_err(|error| os_error(&error))?;
            (policy, resolved.env_id, integrity, file)
        } else {
            let (policy, env_id, integrity) =
                SavedPolicy::load_any(&path).map_err(|error| os_error(&error))?;
            (policy, env_id, integrity, path)
        };
        Ok(Self {
            policy,
            env_id,
            path: file,
            verified: integrity != Integrity::Unchecked,
            rng: Mutex::new(ChaCha8Rng::seed_from_u64(seed)),
        })
    }

    #[getter]
    fn observation_dim(&self) -> usize {
        self.policy.observation_dim()
    }

    #[getter]
    fn goal_dim(&self) -> usize {
        self.policy.goal_dim()
    }

    /// What the actor sees (`agent.policy_input`): `"observation_desired_goal"`, or
    /// `"observation_achieved_desired_goal"`, which reads the achieved goal too.
    #[getter]
    fn policy_input(&self) -> &'static str {
        self.policy.input().name()
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.policy.action_dim()
    }

    /// Actions (`n` x `action_dim`, float32) for `n` rows of observations, achieved goals
    /// (read only by a policy whose input holds them; `None` otherwise) and desired goals: the
    /// deterministic actor's, or with `deterministic=False` a sample of a SAC or TQC actor's
    /// squashed Gaussian (a DDPG actor has nothing to sample and acts deterministically, as in
    /// stable-baselines3).
    #[pyo3(signature = (observations, achieved_goals, desired_goals, deterministic))]
    fn act<'py>(
        &self,
        py: Python<'py>,
        observations: PyReadonlyArray2<'py, f64>,
        achieved_goals: Option<PyReadonlyArray2<'py, f64>>,
        desired_goals: PyReadonlyArray2<'py, f64>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (rows, observation_dim) = (observations.shape()[0], observations.shape()[1]);
        let goal_dim = desired_goals.shape()[1];
        if (observation_dim, goal_dim) != (self.policy.observation_dim(), self.policy.goal_dim())
            || desired_goals.shape()[0] != rows
        {
            return Err(PyValueError::new_err(format!(
                "{} policy acts on observations of shape (n, {}) and desired goals of shape \
                 (n, {}), but got {:?} and {:?}",
                self.env_id,
                self.policy.observation_dim(),
                self.policy.goal_dim(),
                observations.shape(),
                desired_goals.shape()
            )));
        }
        let reads_achieved = self.policy.input() == PolicyInput::ObservationAchievedDesiredGoal;
        let achieved_goals = match (reads_achieved, achieved_goals) {
            (false, _) => Vec::new(),
            (true, None) => {
                return Err(PyValueError::new_err(format!(
                    "the {} policy reads the achieved goal (its policy_input is {}): pass \
                     achieved goals of shape (n, {})",
                    self.env_id,
                    self.policy.input().name(),
                    self.policy.goal_dim()
                )));
            }
            (true, Some(achieved)) => {
                if achieved.shape() != [rows, self.policy.goal_dim()] {
                    return Err(PyValueError::new_err(format!(
                        "{} policy takes achieved goals of shape ({rows}, {}), but got {:?}",
                        self.env_id,
                        self.policy.goal_dim(),
                        achieved.shape()
                    )));
                }
                achieved.as_slice()?.to_vec()
            }
        };
        let observations = observations.as_slice()?.to_vec();
        let desired_goals = desired_goals.as_slice()?.to_vec();
        let action_dim = self.policy.action_dim();
        let actions = py.detach(|| {
            let mut scratch = self.policy.scratch();
            let mut observation = GoalObservation::default();
            let mut actions = vec![0.0; rows * action_dim];
            let mut rng = self
                .rng
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            for (index, ((row, goal), action)) in observations
                .chunks_exact(observation_dim.max(1))
                .zip(desired_goals.chunks_exact(goal_dim.max(1)))
                .zip(actions.chunks_exact_mut(action_dim))
                .enumerate()
            {
                observation.observation.clear();
                observation.observation.extend_from_slice(row);
                observation.achieved_goal.clear();
                if reads_achieved {
                    observation
                        .achieved_goal
                        .extend_from_slice(&achieved_goals[index * goal_dim..][..goal_dim]);
                }
                observation.desired_goal.clear();
                observation.desired_goal.extend_from_slice(goal);
                if deterministic {
                    self.policy.act(&observation, &mut scratch, action);
                } else {
                    // Each row is its own state, so its draws are independent.
                    self.policy.explore(
                        &observation,
                        &Exploration::SamplePolicy {
                            noise_correlation: 0.0,
                        },
                        &mut scratch,
                        (&mut rng, &mut ExplorationNoise::default()),
                        action,
                    );
                }
            }
            actions
        });
        let actions = Array2::from_shape_vec((rows, action_dim), actions)
            .map_err(|error| PyValueError::new_err(error.to_string()))?;
        Ok(actions.into_pyarray(py))
    }
}

/// The reset seeds `dynagoal eval --seed SEED` gives its first `episodes` episodes.
#[pyfunction]
pub fn evaluation_reset_seeds(seed: u64, episodes: usize) -> Vec<u64> {
    let seed_of = reset_seeds(seed);
    (0..episodes).map(seed_of).collect()
}
