//! `dynagoal.train`: one `dynagoal_run` run from Python, with the CLI's semantics (the run
//! crate is the run; this converts arguments and reports back).
//!
//! The run trains on a thread of its own while the calling thread, with the GIL released,
//! waits on a channel of progress events: every 100 ms (or at each event) it takes the GIL to
//! check for signals, so Ctrl-C sets the run's stop flag (the loop checkpoints at the next cycle
//! boundary) and raises `KeyboardInterrupt` once the checkpoint is written; and it feeds the
//! Python reporter (the progress bar) from the calling thread, where notebooks expect it. Python
//! envs step on the run's threads, where Python never delivers signals, so a Ctrl-C can never
//! interrupt an env midway through a step.

use crate::external::{FailureSlot, PythonFactory};
use dynagoal_core::EnvError;
use dynagoal_envs::AssetDir;
use dynagoal_learn::config::{Algorithm, GoalSource};
use dynagoal_learn::metrics::{EpochMetrics, MetricSink};
use dynagoal_learn::train::TrainError;
use dynagoal_run::{
    EnvFactory, EnvSource, FreshRun, Front, Notice, Resumption, RunError, RunOutcome, Start,
    TrainOptions, config_file, error_message,
};
use pyo3::exceptions::{
    PyFileExistsError, PyFileNotFoundError, PyKeyboardInterrupt, PyOSError, PyRuntimeError,
    PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::Duration;

/// How often the waiting thread checks for signals when no event arrives.
const SIGNAL_CHECK_INTERVAL: Duration = Duration::from_millis(100);

/// What the run's thread tells the calling thread.
enum Event {
    Notice(Notice),
    Started {
        env_id: String,
        goals: &'static str,
        seed: u64,
        run_dir: PathBuf,
        resumed: bool,
        total_cycles: usize,
        cycles_done: usize,
    },
    Cycle {
        done: usize,
    },
    Epoch(Vec<(String, f64)>),
}

/// The progress bar's feed: one event per cycle and per epoch.
struct ChannelSink {
    events: Sender<Event>,
    cycles_per_epoch: usize,
}

impl MetricSink for ChannelSink {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        let leading = [
            metrics.epoch as f64,
            metrics.env_steps as f64,
            metrics.wall_time_s,
            metrics.train_success,
            metrics.test_success,
        ];
        let phases = &metrics.phase_times;
        let trailing = [
            metrics.env_steps_per_s,
            metrics.sim_warnings as f64,
            phases.collect_s,
            phases.update_s,
            phases.evaluate_s,
        ];
        let named = |names: &[&str], values: &[f64]| -> Vec<(String, f64)> {
            names
                .iter()
                .zip(values)
                .map(|(name, &value)| (name.to_string(), value))
                .collect()
        };
        let mut row = named(&EpochMetrics::LEADING_COLUMNS, &leading);
        row.extend(metrics.statistics.iter().cloned());
        row.extend(named(&EpochMetrics::TRAILING_COLUMNS, &trailing));
        row.extend(metrics.extra.iter().cloned());
        // A caller that stopped listening has not stopped the run.
        let _ = self.events.send(Event::Epoch(row));
        Ok(())
    }

    fn cycle(&mut self, epoch: usize, cycle: usize) {
        let done = epoch * self.cycles_per_epoch + cycle + 1;
        let _ = self.events.send(Event::Cycle { done });
    }
}

/// What a panic said (its `&str` or `String` payload).
pub(crate) fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|text| text.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".to_string())
}

/// A name of `T`'s list, or the ValueError listing them.
fn parse_name<T: std::str::FromStr<Err = dynagoal_learn::config::UnknownName>>(
    name: &str,
) -> PyResult<T> {
    name.parse()
        .map_err(|error: dynagoal_learn::config::UnknownName| {
            PyValueError::new_err(error.to_string())
        })
}

/// Everything `dynagoal.train` passes down, as a dict (its Python part checks which go
/// together).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct TrainRequest {
    env_id: Option<String>,
    external: Option<Py<PyAny>>,
    reward: Option<(String, f64)>,
    goals: Option<String>,
    algo: Option<String>,
    seed: u64,
    config: Option<PathBuf>,
    presets: Vec<String>,
    overrides: Vec<String>,
    epochs: Option<usize>,
    env_kwargs_json: Option<String>,
    label: Option<String>,
    run_dir: Option<PathBuf>,
    resume: Option<PathBuf>,
    tensorboard: bool,
    /// The models the package carries (registered envs need them).
    assets_dir: Option<PathBuf>,
}

impl TrainRequest {
    fn start(self, py: Python<'_>, failure: &FailureSlot) -> PyResult<Start> {
        let external = self
            .external
            .map(|external| {
                let factory = PythonFactory::new(py, external, self.reward, failure.clone())?;
                PyResult::Ok(Arc::new(factory) as Arc<dyn EnvFactory>)
            })
            .transpose()?;
        if let Some(run_dir) = self.resume {
            return Ok(Start::Resume(Resumption {
                run_dir,
                overrides: self.overrides,
                epochs: self.epochs,
                env: external,
            }));
        }
        let env = match (self.env_id, external) {
            (_, Some(factory)) => EnvSource::External(factory),
            (Some(id), None) => EnvSource::Registered { id },
            (None, None) => return Err(PyValueError::new_err("env is required (or resume)")),
        };
        let env_kwargs = self
            .env_kwargs_json
            .as_deref()
            .map(config_file::parse_env_kwargs)
            .transpose()
            .map_err(|error| PyValueError::new_err(error_message(&error)))?;
        Ok(Start::Fresh(FreshRun {
            env,
            goals: parse_name::<GoalSource>(self.goals.as_deref().unwrap_or("env"))?,
            algo: self
                .algo
                .as_deref()
                .map(parse_name::<Algorithm>)
                .transpose()?,
            seed: self.seed,
            config: self.config,
            presets: self.presets,
            overrides: self.overrides,
            epochs: self.epochs,
            env_kwargs,
            label: self.label,
            run_dir: self.run_dir,
        }))
    }
}

/// What the waiting thread collected besides the run's result.
#[derive(Default)]
struct Waited {
    run_dir: Option<PathBuf>,
    /// Ctrl-C (the `KeyboardInterrupt` Python raised in `check_signals`).
    interrupt: Option<PyErr>,
    /// The reporter raised: the run was stopped, and this is raised instead of a summary.
    reporter_error: Option<PyErr>,
}

/// Hands one event to the Python reporter.
fn report(py: Python<'_>, reporter: &Py<PyAny>, event: Event, waited: &mut Waited) -> PyResult<()> {
    match event {
        Event::Notice(Notice::Warning(text)) => {
            reporter.call_method1(py, "notice", ("warning", text))?;
        }
        Event::Notice(Notice::Note(text)) => {
            reporter.call_method1(py, "notice", ("note", text))?;
        }
        Event::Started {
            env_id,
            goals,
            seed,
            run_dir,
            resumed,
            total_cycles,
            cycles_done,
        } => {
            let info = PyDict::new(py);
            info.set_item("env_id", env_id)?;
            info.set_item("goals", goals)?;
            info.set_item("seed", seed)?;
            info.set_item("run_dir", &run_dir)?;
            info.set_item("resumed", resumed)?;
            info.set_item("total_cycles", total_cycles)?;
            info.set_item("cycles_done", cycles_done)?;
            waited.run_dir = Some(run_dir);
            reporter.call_method1(py, "started", (info,))?;
        }
        Event::Cycle { done } => {
            reporter.call_method1(py, "cycle", (done,))?;
        }
        Event::Epoch(row) => {
            let dict = PyDict::new(py);
            for (name, value) in row {
                dict.set_item(name, value)?;
            }
            reporter.call_method1(py, "epoch", (dict,))?;
        }
    }
    Ok(())
}

/// Waits for the run's thread to hang up, reporting its events and checking for signals.
fn wait(events: &Receiver<Event>, reporter: &Py<PyAny>, stop: &AtomicBool) -> Waited {
    let mut waited = Waited::default();
    loop {
        let event = match events.recv_timeout(SIGNAL_CHECK_INTERVAL) {
            Ok(event) => Some(event),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        Python::attach(|py| {
            // A second Ctrl-C while the checkpoint is written changes nothing: the run stops
            // at its next cycle boundary either way.
            let signal = py.check_signals().err();
            let failed = event.and_then(|event| report(py, reporter, event, &mut waited).err());
            for error in signal.into_iter().chain(failed) {
                stop.store(true, Ordering::Relaxed);
                // Python runs a signal's handler in whatever Python code runs next, which may
                // be the reporter's.
                if error.is_instance_of::<PyKeyboardInterrupt>(py) {
                    waited.interrupt.get_or_insert(error);
                } else {
                    waited.reporter_error.get_or_insert(error);
                }
            }
        });
    }
    waited
}

/// The exception for a run that failed: the Python exception an env or its reward raised (as
/// the cause), or the run's own error as the Python class closest to it.
fn exception(
    py: Python<'_>,
    error: RunError,
    failure: &FailureSlot,
    run_dir: Option<&Path>,
) -> PyErr {
    let message = error_message(&error);
    let started = matches!(error, RunError::Train(_));
    if let Some(cause) = failure.take() {
        let hint = match run_dir {
            Some(dir) if started && dynagoal_learn::checkpoint::has_checkpoint(dir) => format!(
                "; {} keeps its last checkpoint: once the env is fixed, continue it with \
                 dynagoal.train(resume={:?}, env=...)",
                dir.display(),
                dir.display().to_string()
            ),
            Some(dir) if started => format!(
                "; {} stopped before its first checkpoint (start it again)",
                dir.display()
            ),
            _ => String::new(),
        };
        let raised = PyRuntimeError::new_err(format!("{message}{hint}"));
        raised.set_cause(py, Some(cause));
        return raised;
    }
    let not_found = |source: &std::io::Error| source.kind() == std::io::ErrorKind::NotFound;
    match &error {
        RunError::RunDirTaken { .. } => PyFileExistsError::new_err(message),
        RunError::NotARunDir { source, .. } | RunError::ReadConfig { source, .. }
            if not_found(source) =>
        {
            PyFileNotFoundError::new_err(message)
        }
        RunError::NotARunDir { .. }
        | RunError::ReadConfig { .. }
        | RunError::CreateRunDir { .. }
        | RunError::RunDirNotWritable { .. }
        | RunError::RemoveSummary(_)
        | RunError::WriteSummary { .. }
        | RunError::TensorBoard { .. }
        | RunError::Metrics(_) => PyOSError::new_err(message),
        RunError::Train(TrainError::Env(EnvError::External { .. }))
        | RunError::Train(_)
        | RunError::Checkpoint(_)
        | RunError::Env(_) => PyRuntimeError::new_err(message),
        _ => PyValueError::new_err(message),
    }
}

/// Trains one run (see `dynagoal.train`); `reporter` shows its progress. Returns the summary of
/// a finished run; raises `KeyboardInterrupt` after the checkpoint of an interrupted one.
#[pyfunction]
pub fn train(py: Python<'_>, request: TrainRequest, reporter: Py<PyAny>) -> PyResult<Py<PyDict>> {
    let failure = FailureSlot::default();
    let tensorboard = request.tensorboard;
    let assets = request
        .assets_dir
        .clone()
        .map_or_else(AssetDir::locate, AssetDir::new);
    let start = request.start(py, &failure)?;
    let stop = AtomicBool::new(false);
    let (events, received) = channel();
    let (stop, reporter) = (&stop, &reporter);
    let (result, waited) = py.detach(move || {
        std::thread::scope(|scope| {
            let worker = std::thread::Builder::new()
                .name("dynagoal-train".into())
                .spawn_scoped(scope, move || {
                    let notices = events.clone();
                    let prepared = start.prepare(&Front::Python, assets, &mut |notice| {
                        let _ = notices.send(Event::Notice(notice));
                    })?;
                    let resolved = &prepared.resolved;
                    let schedule = &resolved.config.schedule;
                    let _ = events.send(Event::Started {
                        env_id: resolved.env_id.clone(),
                        goals: resolved.goals.name(),
                        seed: resolved.seed,
                        run_dir: prepared.run_dir.clone(),
                        resumed: prepared.is_resumed(),
                        total_cycles: schedule.epochs * schedule.cycles_per_epoch,
                        cycles_done: prepared.cycles_done(),
                    });
                    let sink = ChannelSink {
                        events,
                        cycles_per_epoch: schedule.cycles_per_epoch,
                    };
                    prepared.train(TrainOptions {
                        tensorboard,
                        sinks: vec![Box::new(sink)],
                        stop,
                    })
                })
                .expect("a thread for the run");
            let waited = wait(&received, reporter, stop);
            let result = worker.join().map_err(|panic| panic_message(panic.as_ref()));
            (result, waited)
        })
    });
    let run_dir = waited.run_dir.clone();
    let outcome = match result {
        Ok(Ok(outcome)) => outcome,
        Ok(Err(error)) => return Err(exception(py, error, &failure, run_dir.as_deref())),
        Err(panic) => {
            return Err(PyRuntimeError::new_err(format!(
                "the run's thread panicked (a bug: please report it): {panic}"
            )));
        }
    };
    if let Some(error) = waited.reporter_error {
        return Err(error);
    }
    // Ctrl-C during the last cycle: the run finished (and saved everything), but the user
    // asked to stop, which Python says with KeyboardInterrupt.
    if let (RunOutcome::Finished(_), Some(interrupt)) = (&outcome, waited.interrupt.as_ref()) {
        return Err(interrupt.clone_ref(py));
    }
    let run_dir = run_dir.expect("a run that trained has started");
    match outcome {
        RunOutcome::Finished(summary) => {
            let dict = PyDict::new(py);
            dict.set_item("run_dir", &run_dir)?;
            dict.set_item("epochs", summary.epochs)?;
            dict.set_item("env_steps", summary.env_steps)?;
            dict.set_item("final_test_success", summary.final_test_success)?;
            dict.set_item("wall_time_s", summary.wall_time_s)?;
            Ok(dict.unbind())
        }
        RunOutcome::Interrupted { epoch, cycle } => {
            let message = format!(
                "interrupted at epoch {epoch}, cycle {cycle}; checkpoint written in {}. Resume \
                 with: {}",
                run_dir.display(),
                Front::Python.resume_command(&run_dir)
            );
            let raised = PyKeyboardInterrupt::new_err(message);
            raised.set_cause(py, waited.interrupt);
            Err(raised)
        }
    }
}
