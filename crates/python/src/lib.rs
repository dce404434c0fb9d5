//! `dynagoal._dynagoal`: dynagoal's envs, its vector env, its trainer and saved policies for
//! Python.
//!
//! A thin layer over `dynagoal-envs` (building envs by id, rendering), `dynagoal-core`
//! (`GoalEnv`, the pure `GoalReward`, `EnvSpec::terminates`, the threaded `VectorEnv` and its
//! autoreset modes), `dynagoal-run` (a training run, [`train`]) and `dynagoal-learn` (a saved
//! `Policy`, [`policy`]): it converts arguments and results between Rust and NumPy, releases the
//! GIL around every reset, step, render and training, and turns every error into a Python
//! exception. A Python GoalEnv enters the trainer through [`external`]. The Gymnasium classes
//! (spaces, info dicts, registration), the trainer's arguments and its progress bar are the
//! Python part, `dynagoal/*.py`.

mod external;
mod policy;
mod train;

use dynagoal_core::{
    AutoresetMode, EnvKwargs, EnvSpec, GoalEnv, GoalObservation, GoalReward, ResetOptions,
};
use dynagoal_envs::AssetDir;
use dynagoal_envs::render::{RenderableEnv, Renderer};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

fn value_error(error: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(error.to_string())
}

/// Gymnasium's keyword arguments, which the Python side sends as JSON (`EnvKwargs`'s serde
/// form names an unknown key and the valid ones).
fn parse_kwargs(json: &str) -> PyResult<EnvKwargs> {
    serde_json::from_str(json).map_err(|error| value_error(format!("env kwargs: {error}")))
}

/// Every id `make` accepts, in the registry's order.
#[pyfunction]
fn registered_ids() -> Vec<String> {
    dynagoal_envs::valid_ids()
}

/// The time limit an id is registered with (Gymnasium's `max_episode_steps`).
#[pyfunction]
fn registered_max_episode_steps(id: &str) -> PyResult<usize> {
    dynagoal_envs::registered_max_episode_steps(id).map_err(value_error)
}

fn spec_dict<'py>(py: Python<'py>, spec: &EnvSpec) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("id", &spec.id)?;
    dict.set_item("observation_dim", spec.observation_dim)?;
    dict.set_item("goal_dim", spec.goal_dim)?;
    dict.set_item("action_dim", spec.action_dim)?;
    dict.set_item("action_low", spec.action_low)?;
    dict.set_item("action_high", spec.action_high)?;
    dict.set_item("max_episode_steps", spec.max_episode_steps)?;
    dict.set_item("dt", spec.dt)?;
    dict.set_item("can_terminate", spec.can_terminate)?;
    dict.set_item(
        "can_terminate_without_success",
        spec.can_terminate_without_success,
    )?;
    dict.set_item(
        "reward_shape",
        spec.reward.map(|reward| reward.shape.name()),
    )?;
    dict.set_item(
        "distance_threshold",
        spec.reward.map(|reward| reward.threshold),
    )?;
    Ok(dict)
}

type GoalArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

/// Reward, success and termination of each row pair of goals (`n` x `goal_dim`, C-contiguous),
/// from the spec's pure functions: what the env's steps report for the same goals.
fn goal_functions<'py>(
    py: Python<'py>,
    spec: &EnvSpec,
    achieved: PyReadonlyArray2<'py, f64>,
    desired: PyReadonlyArray2<'py, f64>,
) -> PyResult<GoalArrays<'py>> {
    if achieved.shape() != desired.shape() || achieved.shape()[1] != spec.goal_dim {
        return Err(value_error(format!(
            "achieved goals have shape {:?} and desired goals {:?}; {} goals need shape (n, {})",
            achieved.shape(),
            desired.shape(),
            spec.id,
            spec.goal_dim
        )));
    }
    let (achieved, desired) = (
        achieved.as_slice().map_err(value_error)?,
        desired.as_slice().map_err(value_error)?,
    );
    let pairs = || {
        achieved
            .chunks_exact(spec.goal_dim)
            .zip(desired.chunks_exact(spec.goal_dim))
    };
    // Registered envs always know their reward's form.
    let reward = spec
        .reward
        .ok_or_else(|| value_error(format!("{} has no pure reward", spec.id)))?;
    let distances: Vec<f64> = pairs().map(|(a, d)| GoalReward::distance(a, d)).collect();
    let rewards: Vec<f64> = distances
        .iter()
        .map(|&distance| reward.reward_from_distance(distance))
        .collect();
    let successes: Vec<bool> = distances
        .iter()
        .map(|&distance| reward.success_from_distance(distance))
        .collect();
    let terminated: Vec<bool> = pairs().map(|(a, d)| spec.terminates(a, d)).collect();
    Ok((
        rewards.into_pyarray(py),
        successes.into_pyarray(py),
        terminated.into_pyarray(py),
    ))
}

enum Inner {
    Plain(Box<dyn GoalEnv>),
    Renderable(Box<dyn RenderableEnv>),
}

impl Inner {
    fn env(&mut self) -> &mut dyn GoalEnv {
        match self {
            Inner::Plain(env) => env.as_mut(),
            Inner::Renderable(env) => env.as_mut(),
        }
    }
}

type ObservationArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

fn observation_arrays<'py>(py: Python<'py>, o: &GoalObservation) -> ObservationArrays<'py> {
    (
        PyArray1::from_slice(py, &o.observation),
        PyArray1::from_slice(py, &o.achieved_goal),
        PyArray1::from_slice(py, &o.desired_goal),
    )
}

/// One env. `unsendable`: its renderer's OpenGL context belongs to the thread that made it.
#[pyclass(unsendable, module = "dynagoal._dynagoal")]
struct Env {
    inner: Inner,
    spec: EnvSpec,
    observation: GoalObservation,
    renderer: Option<Renderer>,
    action: Vec<f32>,
}

type ResetResult<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    bool,
);

type StepResult<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
    bool,
    bool,
    bool,
);

#[pymethods]
impl Env {
    #[new]
    fn new(id: &str, kwargs_json: &str, assets_dir: &str, renderable: bool) -> PyResult<Self> {
        let kwargs = parse_kwargs(kwargs_json)?;
        let assets = AssetDir::new(assets_dir);
        let inner = if renderable {
            Inner::Renderable(
                dynagoal_envs::make_renderable_with(id, &kwargs, &assets).map_err(value_error)?,
            )
        } else {
            Inner::Plain(dynagoal_envs::make_with(id, &kwargs, &assets).map_err(value_error)?)
        };
        let mut inner = inner;
        let spec = inner.env().spec().clone();
        Ok(Self {
            observation: GoalObservation::for_spec(&spec),
            action: vec![0.0; spec.action_dim],
            inner,
            spec,
            renderer: None,
        })
    }

    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    /// Starts an episode: `(observation, achieved_goal, desired_goal, is_success)`.
    #[pyo3(signature = (seed=None, goal=None, initial_xy=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        goal: Option<Vec<f64>>,
        initial_xy: Option<[f64; 2]>,
    ) -> PyResult<ResetResult<'py>> {
        let options = ResetOptions {
            seed,
            goal,
            initial_xy,
        };
        let Self {
            inner, observation, ..
        } = self;
        py.detach(|| inner.env().reset(&options, observation))
            .map_err(value_error)?;
        let o = &self.observation;
        let success = self
            .spec
            .reward
            .is_some_and(|reward| reward.is_success(&o.achieved_goal, &o.desired_goal));
        let (obs, achieved, desired) = observation_arrays(py, o);
        Ok((obs, achieved, desired, success))
    }

    /// One step: `(observation, achieved_goal, desired_goal, reward, terminated, truncated,
    /// is_success)`; `truncated` is the env's own time limit.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepResult<'py>> {
        self.action.clear();
        self.action.extend(action.as_array().iter().copied());
        let Self {
            inner,
            observation,
            action,
            ..
        } = self;
        let outcome = py
            .detach(|| inner.env().step(action, observation))
            .map_err(value_error)?;
        let (obs, achieved, desired) = observation_arrays(py, &self.observation);
        Ok((
            obs,
            achieved,
            desired,
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
            outcome.is_success,
        ))
    }

    /// Replaces the episode's goal: `(observation, achieved_goal, desired_goal)`.
    fn set_goal<'py>(
        &mut self,
        py: Python<'py>,
        goal: Vec<f64>,
    ) -> PyResult<ObservationArrays<'py>> {
        let Self {
            inner, observation, ..
        } = self;
        inner
            .env()
            .set_goal(&goal, observation)
            .map_err(value_error)?;
        Ok(observation_arrays(py, &self.observation))
    }

    /// The current state as an RGB frame, `(height, width, 3)` uint8.
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        let Inner::Renderable(env) = &mut self.inner else {
            return Err(value_error(format!(
                "{} was made without a render mode; make it with render_mode=\"rgb_array\"",
                self.spec.id
            )));
        };
        let size = self.renderer.as_ref().map(|r| (r.width(), r.height()));
        if size != Some((width, height)) {
            self.renderer = None;
            let renderer = Renderer::new(env.as_mut(), width, height)
                .map_err(|error| PyRuntimeError::new_err(error.to_string()))?;
            self.renderer = Some(renderer);
        }
        let renderer = self.renderer.as_mut().expect("made above");
        let frame = renderer
            .render(env.as_mut(), "")
            .map_err(|error| PyRuntimeError::new_err(error.to_string()))?;
        let shape = (frame.height as usize, frame.width as usize, 3);
        let frame = Array3::from_shape_vec(shape, frame.rgb).map_err(value_error)?;
        Ok(frame.into_pyarray(py))
    }

    /// `(reward, is_success, terminated)` of each row of goals, as the env's steps compute them.
    fn goal_functions<'py>(
        &self,
        py: Python<'py>,
        achieved: PyReadonlyArray2<'py, f64>,
        desired: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<GoalArrays<'py>> {
        goal_functions(py, &self.spec, achieved, desired)
    }
}

/// What every env of a vector did in the last call, copied out while the GIL was released.
struct Batch {
    observation: Vec<f64>,
    achieved_goal: Vec<f64>,
    desired_goal: Vec<f64>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    is_success: Vec<bool>,
    was_reset: Vec<bool>,
    has_final: Vec<bool>,
    final_observation: Vec<f64>,
    final_achieved_goal: Vec<f64>,
    final_desired_goal: Vec<f64>,
    final_success: Vec<bool>,
}

impl Batch {
    fn of(vector: &dynagoal_core::VectorEnv) -> Self {
        let n = vector.num_envs();
        let spec = vector.spec();
        let (o, g) = (spec.observation_dim, spec.goal_dim);
        let mut batch = Batch {
            observation: Vec::with_capacity(n * o),
            achieved_goal: Vec::with_capacity(n * g),
            desired_goal: Vec::with_capacity(n * g),
            reward: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            is_success: Vec::with_capacity(n),
            was_reset: Vec::with_capacity(n),
            has_final: Vec::with_capacity(n),
            final_observation: Vec::with_capacity(n * o),
            final_achieved_goal: Vec::with_capacity(n * g),
            final_desired_goal: Vec::with_capacity(n * g),
            final_success: Vec::with_capacity(n),
        };
        for index in 0..n {
            let current = vector.observation(index);
            let last = vector.last(index);
            batch.observation.extend(&current.observation);
            batch.achieved_goal.extend(&current.achieved_goal);
            batch.desired_goal.extend(&current.desired_goal);
            batch.reward.push(last.reward);
            batch.terminated.push(last.terminated);
            batch.truncated.push(last.truncated);
            batch.is_success.push(last.is_success);
            batch.was_reset.push(last.was_reset);
            batch.has_final.push(last.has_final);
            batch.final_success.push(last.final_success);
            let last_episode = vector.final_observation(index);
            batch.final_observation.extend(&last_episode.observation);
            batch
                .final_achieved_goal
                .extend(&last_episode.achieved_goal);
            batch.final_desired_goal.extend(&last_episode.desired_goal);
        }
        batch
    }

    fn into_dict<'py>(self, py: Python<'py>, spec: &EnvSpec) -> PyResult<Bound<'py, PyDict>> {
        let n = self.reward.len();
        let matrix = |values: Vec<f64>, columns: usize| {
            Array2::from_shape_vec((n, columns), values)
                .map(|array| array.into_pyarray(py))
                .map_err(value_error)
        };
        let (o, g) = (spec.observation_dim, spec.goal_dim);
        let dict = PyDict::new(py);
        dict.set_item("observation", matrix(self.observation, o)?)?;
        dict.set_item("achieved_goal", matrix(self.achieved_goal, g)?)?;
        dict.set_item("desired_goal", matrix(self.desired_goal, g)?)?;
        dict.set_item("reward", self.reward.into_pyarray(py))?;
        dict.set_item("terminated", self.terminated.into_pyarray(py))?;
        dict.set_item("truncated", self.truncated.into_pyarray(py))?;
        dict.set_item("is_success", self.is_success.into_pyarray(py))?;
        dict.set_item("was_reset", self.was_reset.into_pyarray(py))?;
        dict.set_item("has_final", self.has_final.into_pyarray(py))?;
        dict.set_item("final_observation", matrix(self.final_observation, o)?)?;
        dict.set_item("final_achieved_goal", matrix(self.final_achieved_goal, g)?)?;
        dict.set_item("final_desired_goal", matrix(self.final_desired_goal, g)?)?;
        dict.set_item("final_success", self.final_success.into_pyarray(py))?;
        Ok(dict)
    }
}

/// N envs of one id stepped on Rust threads (`dynagoal_core::VectorEnv`). The mutex makes the
/// object shareable between Python threads; it is only ever locked with the GIL released, so a
/// thread waiting for it cannot block one that needs the GIL.
#[pyclass(module = "dynagoal._dynagoal")]
struct VectorEnv {
    inner: Mutex<dynagoal_core::VectorEnv>,
    spec: EnvSpec,
}

impl VectorEnv {
    fn locked<T: Send>(
        &self,
        py: Python<'_>,
        work: impl FnOnce(&mut dynagoal_core::VectorEnv) -> Result<T, dynagoal_core::VectorError> + Send,
    ) -> PyResult<T> {
        py.detach(|| {
            let mut vector = self.inner.lock().map_err(|_| {
                PyRuntimeError::new_err("the vector env was poisoned by a panic in another thread")
            })?;
            work(&mut vector).map_err(value_error)
        })
    }
}

#[pymethods]
impl VectorEnv {
    #[new]
    #[pyo3(signature = (id, kwargs_json, assets_dir, num_envs, autoreset_mode, num_threads=None))]
    fn new(
        id: &str,
        kwargs_json: &str,
        assets_dir: &str,
        num_envs: usize,
        autoreset_mode: &str,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1"));
        }
        let mode = AutoresetMode::from_name(autoreset_mode).ok_or_else(|| {
            value_error(format!(
                "autoreset mode {autoreset_mode:?} is not one of next_step, same_step, disabled"
            ))
        })?;
        if num_threads == Some(0) {
            return Err(value_error("num_threads must be at least 1"));
        }
        let kwargs = parse_kwargs(kwargs_json)?;
        let assets = AssetDir::new(assets_dir);
        let envs = (0..num_envs)
            .map(|_| dynagoal_envs::make_with(id, &kwargs, &assets))
            .collect::<Result<Vec<_>, _>>()
            .map_err(value_error)?;
        let threads = num_threads.unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
        });
        let vector = dynagoal_core::VectorEnv::new(envs, mode, threads.min(num_envs))
            .map_err(value_error)?;
        Ok(Self {
            spec: vector.spec().clone(),
            inner: Mutex::new(vector),
        })
    }

    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    /// Resets the envs a mask selects (all without one), env `i` reseeded with `seeds[i]`.
    #[pyo3(signature = (seeds=None, mask=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seeds: Option<Vec<Option<u64>>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let batch = self.locked(py, |vector| {
            vector.reset(seeds.as_deref(), mask.as_deref())?;
            Ok(Batch::of(vector))
        })?;
        batch.into_dict(py, &self.spec)
    }

    /// Steps every env with its row of `actions` (`num_envs` x `action_dim`).
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let actions: Vec<f32> = actions.as_array().iter().copied().collect();
        let batch = self.locked(py, |vector| {
            vector.step(&actions)?;
            Ok(Batch::of(vector))
        })?;
        batch.into_dict(py, &self.spec)
    }

    /// Whether a reset or step runs on another thread now. The lock is only taken with the GIL
    /// released, so a Python thread that sees it held ran while Rust stepped.
    fn busy(&self) -> bool {
        matches!(
            self.inner.try_lock(),
            Err(std::sync::TryLockError::WouldBlock)
        )
    }

    /// `(reward, is_success, terminated)` of each row of goals, as the envs' steps compute them.
    fn goal_functions<'py>(
        &self,
        py: Python<'py>,
        achieved: PyReadonlyArray2<'py, f64>,
        desired: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<GoalArrays<'py>> {
        goal_functions(py, &self.spec, achieved, desired)
    }
}

#[pymodule]
fn _dynagoal(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add_function(wrap_pyfunction!(registered_ids, module)?)?;
    module.add_function(wrap_pyfunction!(registered_max_episode_steps, module)?)?;
    module.add_class::<Env>()?;
    module.add_class::<VectorEnv>()?;
    module.add_function(wrap_pyfunction!(train::train, module)?)?;
    module.add_class::<policy::Policy>()?;
    module.add_function(wrap_pyfunction!(policy::evaluation_reset_seeds, module)?)?;
    Ok(())
}
