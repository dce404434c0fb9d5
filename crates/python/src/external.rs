//! A Python GoalEnv as core's `GoalEnv`, and its `compute_reward` as core's `BatchReward`, so
//! the Rust trainer drives a user's env (`dynagoal.train(env=<callable>)`).
//!
//! The Python part (`dynagoal/external.py`) checks the env (spaces, time limit, reward shape)
//! and hands over plain float64 arrays; this side converts them, keeps core's episode clock
//! (the time limit and "reset before step"), and turns a Python exception into an
//! `EnvError::External` / `RewardError`, keeping the exception itself in a [`FailureSlot`] so
//! that the training call can raise it (as the cause) when the run stops. Each call takes the
//! GIL; the trainer's threads call from outside it.

use dynagoal_core::{
    BatchReward, EnvError, EnvSpec, EpisodeClock, GoalEnv, GoalObservation, GoalReward,
    ResetOptions, RewardError, RewardShape, StepOutcome,
};
use dynagoal_run::{CheckedReward, EnvFactory};
use numpy::ndarray::ArrayView2;
use numpy::{PyArray1, PyReadonlyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex};

/// The first Python exception an env or its reward raised during a run.
#[derive(Clone, Default)]
pub struct FailureSlot(Arc<Mutex<Option<PyErr>>>);

impl FailureSlot {
    /// Keeps `error` (unless an earlier one is kept) and describes it for the Rust error.
    fn record(&self, py: Python<'_>, what: &str, error: PyErr) -> String {
        let message = format!("{what} raised {}", describe(py, &error));
        if let Ok(mut slot) = self.0.lock()
            && slot.is_none()
        {
            *slot = Some(error);
        }
        message
    }

    pub fn take(&self) -> Option<PyErr> {
        self.0.lock().ok().and_then(|mut slot| slot.take())
    }
}

/// `ValueError: boom`: the exception's type and message.
fn describe(py: Python<'_>, error: &PyErr) -> String {
    let name = error
        .get_type(py)
        .name()
        .map_or_else(|_| "an exception".to_string(), |name| name.to_string());
    format!("{name}: {}", error.value(py))
}

/// `object.name(*args)`. A Rust panic inside the call (PyO3 resumes one when the Python code
/// raised a `PanicException`, e.g. from another extension) comes back as an exception: it must
/// not unwind through the trainer's threads.
fn call<'py>(
    py: Python<'py>,
    object: &Py<PyAny>,
    name: &str,
    args: impl pyo3::call::PyCallArgs<'py>,
) -> PyResult<Py<PyAny>> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        object.call_method1(py, name, args)
    }))
    .unwrap_or_else(|panic| {
        Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
            "{name} panicked: {}",
            crate::train::panic_message(panic.as_ref())
        )))
    })
}

/// The spec the Python part reports for one env (`GoalEnvAdapter.spec()`).
fn spec_from(
    py: Python<'_>,
    id: &str,
    adapter: &Py<PyAny>,
    reward: Option<GoalReward>,
) -> PyResult<EnvSpec> {
    let spec = call(py, adapter, "spec", ())?;
    let spec = spec.bind(py).cast::<PyDict>()?;
    let item = |key: &str| -> PyResult<Bound<'_, PyAny>> {
        spec.get_item(key)?
            .ok_or_else(|| PyValueError::new_err(format!("the env spec has no {key}")))
    };
    Ok(EnvSpec {
        id: id.to_string(),
        observation_dim: item("observation_dim")?.extract()?,
        goal_dim: item("goal_dim")?.extract()?,
        action_dim: item("action_dim")?.extract()?,
        action_low: item("action_low")?.extract()?,
        action_high: item("action_high")?.extract()?,
        max_episode_steps: item("max_episode_steps")?.extract()?,
        dt: item("dt")?.extract()?,
        reward,
        // Unknown for a Python env; the loop reads `terminated` from each step.
        can_terminate: true,
        can_terminate_without_success: true,
        effector_position: None,
    })
}

/// What `dynagoal.train(env=<callable>)` trains on: the Python `ExternalEnv` (which makes
/// adapters and holds the reward function), its id, and the reward form the user declared.
pub struct PythonFactory {
    external: Py<PyAny>,
    id: String,
    declared: Option<GoalReward>,
    failure: FailureSlot,
}

impl PythonFactory {
    /// `declared`: `(shape name, threshold)` of a `dynagoal.RewardForm`, if one was given.
    pub fn new(
        py: Python<'_>,
        external: Py<PyAny>,
        declared: Option<(String, f64)>,
        failure: FailureSlot,
    ) -> PyResult<Self> {
        let id: String = external.getattr(py, "id")?.extract(py)?;
        let declared = declared
            .map(|(name, threshold)| {
                let shape = RewardShape::from_name(&name).ok_or_else(|| {
                    let names: Vec<&str> = RewardShape::ALL.iter().map(|s| s.name()).collect();
                    PyValueError::new_err(format!(
                        "unknown reward shape {name:?}; shapes: {}",
                        names.join(", ")
                    ))
                })?;
                if !(threshold.is_finite() && threshold >= 0.0) {
                    return Err(PyValueError::new_err(format!(
                        "the reward's threshold is {threshold}; it must be a finite distance >= 0"
                    )));
                }
                Ok(GoalReward {
                    shape,
                    threshold,
                    // Only termination reads it, and a Python env reports its own.
                    success_boundary: shape.gymnasium_success_boundary(),
                })
            })
            .transpose()?;
        Ok(Self {
            external,
            id,
            declared,
            failure,
        })
    }
}

impl EnvFactory for PythonFactory {
    fn id(&self) -> &str {
        &self.id
    }

    fn make(&self) -> Result<Box<dyn GoalEnv>, EnvError> {
        Python::attach(|py| {
            let made = call(py, &self.external, "make", ()).and_then(|adapter| {
                Ok((spec_from(py, &self.id, &adapter, self.declared)?, adapter))
            });
            match made {
                Ok((spec, adapter)) => Ok(Box::new(PythonEnv {
                    clock: EpisodeClock::new(spec.max_episode_steps),
                    spec,
                    adapter,
                    failure: self.failure.clone(),
                }) as Box<dyn GoalEnv>),
                Err(error) => Err(EnvError::External {
                    env_id: self.id.clone(),
                    message: self.failure.record(py, "making the env", error),
                }),
            }
        })
    }

    fn reward(&self) -> Arc<dyn BatchReward> {
        let reward = Arc::new(PythonReward {
            external: Python::attach(|py| self.external.clone_ref(py)),
            failure: self.failure.clone(),
        });
        match self.declared {
            Some(declared) => Arc::new(CheckedReward::new(declared, reward)),
            None => reward,
        }
    }
}

/// One Python GoalEnv (its adapter) behind core's `GoalEnv`.
struct PythonEnv {
    adapter: Py<PyAny>,
    spec: EnvSpec,
    clock: EpisodeClock,
    failure: FailureSlot,
}

impl PythonEnv {
    fn external(&self, py: Python<'_>, what: &str, error: PyErr) -> EnvError {
        EnvError::External {
            env_id: self.spec.id.clone(),
            message: self.failure.record(py, what, error),
        }
    }
}

/// Copies `(observation, achieved_goal, desired_goal)` float64 arrays into `out`, checking
/// their lengths against the spec.
fn write_observation(
    spec: &EnvSpec,
    arrays: (
        PyReadonlyArray1<'_, f64>,
        PyReadonlyArray1<'_, f64>,
        PyReadonlyArray1<'_, f64>,
    ),
    out: &mut GoalObservation,
) -> PyResult<()> {
    let (observation, achieved, desired) = arrays;
    for (name, array, len, target) in [
        (
            "observation",
            &observation,
            spec.observation_dim,
            &mut out.observation,
        ),
        (
            "achieved_goal",
            &achieved,
            spec.goal_dim,
            &mut out.achieved_goal,
        ),
        (
            "desired_goal",
            &desired,
            spec.goal_dim,
            &mut out.desired_goal,
        ),
    ] {
        let values = array.as_slice()?;
        if values.len() != len {
            return Err(PyValueError::new_err(format!(
                "{name} has {} values; the env's space says {len}",
                values.len()
            )));
        }
        target.clear();
        target.extend_from_slice(values);
    }
    Ok(())
}

type ObservationTuple<'py> = (
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
);

impl GoalEnv for PythonEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(
        &mut self,
        options: &ResetOptions,
        observation: &mut GoalObservation,
    ) -> Result<(), EnvError> {
        dynagoal_core::env::validate_reset(&self.spec, options)?;
        if options.initial_xy.is_some() {
            return Err(EnvError::NoInitialPosition {
                env_id: self.spec.id.clone(),
            });
        }
        Python::attach(|py| {
            let result = call(
                py,
                &self.adapter,
                "reset",
                (options.seed, options.goal.clone()),
            )
            .and_then(|arrays| {
                let arrays: ObservationTuple<'_> = arrays.extract(py)?;
                write_observation(&self.spec, arrays, observation)
            });
            result.map_err(|error| self.external(py, "reset", error))
        })?;
        self.clock.start();
        Ok(())
    }

    fn set_goal(
        &mut self,
        goal: &[f64],
        observation: &mut GoalObservation,
    ) -> Result<(), EnvError> {
        self.clock.check_set_goal(&self.spec, goal)?;
        Python::attach(|py| {
            let result = call(py, &self.adapter, "set_goal", (goal.to_vec(),)).and_then(|arrays| {
                let arrays: ObservationTuple<'_> = arrays.extract(py)?;
                write_observation(&self.spec, arrays, observation)
            });
            result.map_err(|error| self.external(py, "set_goal", error))
        })
    }

    fn step(
        &mut self,
        action: &[f32],
        observation: &mut GoalObservation,
    ) -> Result<StepOutcome, EnvError> {
        self.clock.check_step(&self.spec, action)?;
        let (reward, terminated, truncated, is_success) = Python::attach(|py| {
            let result = call(
                py,
                &self.adapter,
                "step",
                (PyArray1::from_slice(py, action),),
            )
            .and_then(|out| {
                let (o, a, d, reward, terminated, truncated, success): (
                    PyReadonlyArray1<'_, f64>,
                    PyReadonlyArray1<'_, f64>,
                    PyReadonlyArray1<'_, f64>,
                    f64,
                    bool,
                    bool,
                    bool,
                ) = out.extract(py)?;
                write_observation(&self.spec, (o, a, d), observation)?;
                Ok((reward, terminated, truncated, success))
            });
            result.map_err(|error| self.external(py, "step", error))
        })?;
        // The spec's time limit holds whatever wrappers the env has.
        let limit = self.clock.tick();
        Ok(StepOutcome {
            reward,
            terminated,
            truncated: truncated || limit,
            is_success,
            warning: None,
        })
    }
}

/// A Python env's `compute_reward`, batched: one call per sampled batch (`ExternalEnv
/// .compute_reward`, which calls the env's and checks the shape it returns).
struct PythonReward {
    external: Py<PyAny>,
    failure: FailureSlot,
}

impl BatchReward for PythonReward {
    fn rewards(
        &self,
        achieved_goals: &[f32],
        desired_goals: &[f32],
        goal_dim: usize,
        rewards: &mut [f32],
    ) -> Result<(), RewardError> {
        let rows = rewards.len();
        Python::attach(|py| {
            let matrix = |values: &[f32]| -> PyResult<_> {
                let view = ArrayView2::from_shape((rows, goal_dim), values)
                    .map_err(|error| PyValueError::new_err(error.to_string()))?;
                Ok(view.mapv(f64::from).to_pyarray(py))
            };
            let result = (|| -> PyResult<()> {
                let (achieved, desired) = (matrix(achieved_goals)?, matrix(desired_goals)?);
                let out = call(py, &self.external, "compute_reward", (achieved, desired))?;
                let out: PyReadonlyArray1<'_, f64> = out.extract(py)?;
                let values = out.as_slice()?;
                if values.len() != rows {
                    return Err(PyValueError::new_err(format!(
                        "compute_reward returned {} rewards for {rows} goal pairs",
                        values.len()
                    )));
                }
                for (reward, &value) in rewards.iter_mut().zip(values) {
                    *reward = value as f32;
                }
                Ok(())
            })();
            result.map_err(|error| RewardError(self.failure.record(py, "compute_reward", error)))
        })
    }

    fn reward_range(&self) -> (f64, f64) {
        (f64::NEG_INFINITY, f64::INFINITY)
    }
}
