//! N copies of one goal env stepped together on threads, with Gymnasium's `VectorEnv`
//! autoreset semantics (`gymnasium.vector.AutoresetMode`).
//!
//! The Python vector env is a view of this type: it adds no semantics of its own. Each env is
//! independent and keeps its own generator (an autoreset continues it, as Gymnasium's
//! `env.reset()` without a seed does), so a vector of N envs equals N single envs driven by the
//! same autoreset rule, whatever the number of threads.

use crate::env::{EnvError, EnvSpec, GoalEnv, GoalObservation, ResetOptions, validate_action};

/// When an env whose episode ended is reset (Gymnasium's `AutoresetMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AutoresetMode {
    /// Gymnasium's default: the step after the one that ended an episode resets the env instead
    /// of stepping it (reward 0, neither terminated nor truncated).
    NextStep,
    /// The step that ends an episode resets the env at once; the episode's last observation and
    /// success are kept as the final ones.
    SameStep,
    /// Never: the caller resets ended envs with a reset mask.
    Disabled,
}

impl AutoresetMode {
    /// Gymnasium's names: `next_step`, `same_step`, `disabled` (its enum's values).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "next_step" => Some(Self::NextStep),
            "same_step" => Some(Self::SameStep),
            "disabled" => Some(Self::Disabled),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::NextStep => "next_step",
            Self::SameStep => "same_step",
            Self::Disabled => "disabled",
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VectorError {
    #[error("a vector env needs at least one env")]
    Empty,
    #[error("env {index} is {got}, but env 0 is {expected}: a vector env holds copies of one env")]
    Mismatch {
        index: usize,
        expected: String,
        got: String,
    },
    #[error("{name} has {got} entries, but there are {num_envs} envs")]
    Length {
        name: &'static str,
        num_envs: usize,
        got: usize,
    },
    #[error(
        "actions hold {got} values, but {num_envs} envs with {action_dim} action values each need {}",
        num_envs * action_dim
    )]
    ActionsLength {
        num_envs: usize,
        action_dim: usize,
        got: usize,
    },
    #[error(
        "env {index}'s episode ended and autoreset is disabled: reset it first (a reset with a mask that selects it)"
    )]
    EpisodeEnded { index: usize },
    #[error("env {index}: {source}")]
    Env { index: usize, source: EnvError },
}

/// One env of the vector and what its last reset or step left.
struct Slot {
    env: Box<dyn GoalEnv>,
    observation: GoalObservation,
    /// SameStep: the observation that ended the episode, before the reset replaced it.
    final_observation: GoalObservation,
    last: SlotStep,
    /// The episode ended: NextStep resets at the next step, Disabled refuses to step until a reset.
    needs_reset: bool,
    started: bool,
}

/// What one env did in the last call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlotStep {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// Success of the current observation's goals (after a reset: of the reset observation).
    pub is_success: bool,
    /// NextStep: this env was reset instead of stepped.
    pub was_reset: bool,
    /// SameStep: this env's episode ended and it was reset; the final observation holds the
    /// episode's last observation and `final_success` its success.
    pub has_final: bool,
    pub final_success: bool,
    /// The simulator reported a problem during the step.
    pub sim_warning: bool,
}

/// N envs of one spec, stepped together.
pub struct VectorEnv {
    slots: Vec<Slot>,
    spec: EnvSpec,
    mode: AutoresetMode,
    threads: usize,
}

impl VectorEnv {
    /// `envs` must share one spec; `threads` (at least 1) is how many threads step them.
    pub fn new(
        envs: Vec<Box<dyn GoalEnv>>,
        mode: AutoresetMode,
        threads: usize,
    ) -> Result<Self, VectorError> {
        let spec = envs.first().ok_or(VectorError::Empty)?.spec().clone();
        for (index, env) in envs.iter().enumerate() {
            if *env.spec() != spec {
                return Err(VectorError::Mismatch {
                    index,
                    expected: format!("{spec:?}"),
                    got: format!("{:?}", env.spec()),
                });
            }
        }
        let slots = envs
            .into_iter()
            .map(|env| Slot {
                env,
                observation: GoalObservation::for_spec(&spec),
                final_observation: GoalObservation::for_spec(&spec),
                last: SlotStep::default(),
                needs_reset: false,
                started: false,
            })
            .collect();
        Ok(Self {
            slots,
            spec,
            mode,
            threads: threads.max(1),
        })
    }

    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }

    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }

    /// Resets the envs whose `mask` entry is true (all without a mask), reseeding env `i` with
    /// `seeds[i]` where given (`None` continues its generator).
    pub fn reset(
        &mut self,
        seeds: Option<&[Option<u64>]>,
        mask: Option<&[bool]>,
    ) -> Result<(), VectorError> {
        let num_envs = self.num_envs();
        check_length("seeds", seeds.map(<[_]>::len), num_envs)?;
        check_length("reset mask", mask.map(<[_]>::len), num_envs)?;
        let spec = &self.spec;
        for_each_slot(&mut self.slots, self.threads, |index, slot| {
            if !mask.is_none_or(|mask| mask[index]) {
                return Ok(());
            }
            let options = ResetOptions {
                seed: seeds.and_then(|seeds| seeds[index]),
                ..ResetOptions::default()
            };
            slot.reset(spec, &options)
                .map_err(|source| VectorError::Env { index, source })
        })
    }

    /// Steps every env with its row of `actions` (`num_envs` x `action_dim`, row-major), under
    /// the autoreset mode. Every action and every env is checked before any env moves, so a
    /// rejected call changes nothing.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), VectorError> {
        let dim = self.spec.action_dim;
        let num_envs = self.num_envs();
        if actions.len() != num_envs * dim {
            return Err(VectorError::ActionsLength {
                num_envs,
                action_dim: dim,
                got: actions.len(),
            });
        }
        for (index, (slot, action)) in self.slots.iter().zip(actions.chunks_exact(dim)).enumerate()
        {
            let error = |source| VectorError::Env { index, source };
            validate_action(&self.spec, action).map_err(error)?;
            if !slot.started {
                return Err(error(EnvError::NotReset(self.spec.id.clone())));
            }
            if self.mode == AutoresetMode::Disabled && slot.needs_reset {
                return Err(VectorError::EpisodeEnded { index });
            }
        }
        let (spec, mode) = (&self.spec, self.mode);
        for_each_slot(&mut self.slots, self.threads, |index, slot| {
            let action = &actions[index * dim..(index + 1) * dim];
            slot.step(spec, mode, action)
                .map_err(|source| VectorError::Env { index, source })
        })
    }

    /// Env `index`'s current observation.
    pub fn observation(&self, index: usize) -> &GoalObservation {
        &self.slots[index].observation
    }

    /// Env `index`'s last episode's final observation (valid where `last(index).has_final`).
    pub fn final_observation(&self, index: usize) -> &GoalObservation {
        &self.slots[index].final_observation
    }

    /// What env `index` did in the last reset or step.
    pub fn last(&self, index: usize) -> SlotStep {
        self.slots[index].last
    }
}

/// Runs `work` on every slot, the slots split into contiguous chunks over the threads; the
/// first error in env order is returned.
fn for_each_slot<F>(slots: &mut [Slot], threads: usize, work: F) -> Result<(), VectorError>
where
    F: Fn(usize, &mut Slot) -> Result<(), VectorError> + Sync,
{
    let threads = threads.min(slots.len());
    let run_chunk = |start: usize, chunk: &mut [Slot]| -> Result<(), VectorError> {
        let mut first_error = Ok(());
        for (offset, slot) in chunk.iter_mut().enumerate() {
            let result = work(start + offset, slot);
            if first_error.is_ok() {
                first_error = result;
            }
        }
        first_error
    };
    if threads <= 1 {
        return run_chunk(0, slots);
    }
    let chunk_len = slots.len().div_ceil(threads);
    let run_chunk = &run_chunk;
    std::thread::scope(|scope| {
        let mut chunks = slots.chunks_mut(chunk_len).enumerate();
        let (_, first) = chunks.next().expect("at least one env");
        let handles: Vec<_> = chunks
            .map(|(number, chunk)| scope.spawn(move || run_chunk(number * chunk_len, chunk)))
            .collect();
        // The calling thread takes the first chunk instead of waiting idle.
        let mut result = run_chunk(0, first);
        for handle in handles {
            let chunk_result = handle
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            if result.is_ok() {
                result = chunk_result;
            }
        }
        result
    })
}

fn check_length(
    name: &'static str,
    got: Option<usize>,
    num_envs: usize,
) -> Result<(), VectorError> {
    match got {
        Some(got) if got != num_envs => Err(VectorError::Length {
            name,
            num_envs,
            got,
        }),
        _ => Ok(()),
    }
}

impl Slot {
    fn reset(&mut self, spec: &EnvSpec, options: &ResetOptions) -> Result<(), EnvError> {
        self.env.reset(options, &mut self.observation)?;
        self.started = true;
        self.needs_reset = false;
        self.last = SlotStep {
            is_success: spec.reward.is_some_and(|reward| {
                reward.is_success(
                    &self.observation.achieved_goal,
                    &self.observation.desired_goal,
                )
            }),
            was_reset: true,
            ..SlotStep::default()
        };
        Ok(())
    }

    fn step(
        &mut self,
        spec: &EnvSpec,
        mode: AutoresetMode,
        action: &[f32],
    ) -> Result<(), EnvError> {
        if mode == AutoresetMode::NextStep && self.needs_reset {
            return self.reset(spec, &ResetOptions::default());
        }
        let outcome = self.env.step(action, &mut self.observation)?;
        let ended = outcome.terminated || outcome.truncated;
        self.last = SlotStep {
            reward: outcome.reward,
            terminated: outcome.terminated,
            truncated: outcome.truncated,
            is_success: outcome.is_success,
            sim_warning: outcome.warning.is_some(),
            ..SlotStep::default()
        };
        match mode {
            AutoresetMode::NextStep | AutoresetMode::Disabled => self.needs_reset = ended,
            AutoresetMode::SameStep if ended => {
                self.final_observation.clone_from(&self.observation);
                let last = self.last;
                self.reset(spec, &ResetOptions::default())?;
                self.last = SlotStep {
                    has_final: true,
                    final_success: last.is_success,
                    is_success: self.last.is_success,
                    was_reset: false,
                    ..last
                };
            }
            AutoresetMode::SameStep => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::point::PointReach;

    fn point_envs(n: usize, steps: usize) -> Vec<Box<dyn GoalEnv>> {
        (0..n)
            .map(|_| Box::new(PointReach::with_max_episode_steps(steps)) as Box<dyn GoalEnv>)
            .collect()
    }

    /// One env driven by hand under `mode`, for comparison with the vector: the observations
    /// after every call, flattened, and the step flags.
    fn single_trace(
        mode: AutoresetMode,
        seed: u64,
        actions: &[[f32; 2]],
        steps: usize,
    ) -> Vec<f64> {
        let mut env = PointReach::with_max_episode_steps(steps);
        let spec = env.spec().clone();
        let mut observation = GoalObservation::for_spec(&spec);
        env.reset(&ResetOptions::seeded(seed), &mut observation)
            .unwrap();
        let mut trace = observation.observation.clone();
        let mut needs_reset = false;
        for action in actions {
            if mode == AutoresetMode::NextStep && needs_reset {
                env.reset(&ResetOptions::default(), &mut observation)
                    .unwrap();
                needs_reset = false;
                trace.extend([0.0, 0.0, 0.0]);
            } else {
                let outcome = env.step(action, &mut observation).unwrap();
                let ended = outcome.terminated || outcome.truncated;
                trace.extend([outcome.reward, f64::from(u8::from(outcome.truncated)), 0.0]);
                if mode == AutoresetMode::NextStep {
                    needs_reset = ended;
                }
                if mode == AutoresetMode::SameStep && ended {
                    trace.extend(observation.observation.iter().copied());
                    env.reset(&ResetOptions::default(), &mut observation)
                        .unwrap();
                }
            }
            trace.extend(observation.observation.iter().copied());
        }
        trace
    }

    fn vector_traces(mode: AutoresetMode, threads: usize, n: usize) -> Vec<Vec<f64>> {
        let steps = 3;
        let mut vector = VectorEnv::new(point_envs(n, steps), mode, threads).unwrap();
        let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| Some(10 + i)).collect();
        vector.reset(Some(&seeds), None).unwrap();
        let mut traces: Vec<Vec<f64>> = (0..n)
            .map(|i| vector.observation(i).observation.clone())
            .collect();
        for t in 0..8 {
            let actions: Vec<f32> = (0..n)
                .flat_map(|i| [0.1 * (t as f32) - 0.3, 0.05 * i as f32])
                .collect();
            vector.step(&actions).unwrap();
            for (i, trace) in traces.iter_mut().enumerate() {
                let last = vector.last(i);
                if last.was_reset {
                    assert_eq!(mode, AutoresetMode::NextStep);
                    trace.extend([0.0, 0.0, 0.0]);
                } else {
                    trace.extend([last.reward, f64::from(u8::from(last.truncated)), 0.0]);
                }
                if last.has_final {
                    trace.extend(vector.final_observation(i).observation.iter().copied());
                }
                trace.extend(vector.observation(i).observation.iter().copied());
            }
        }
        traces
    }

    #[test]
    fn a_vector_equals_single_envs_under_each_mode_and_thread_count() {
        let n = 3;
        for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            let expected: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    let actions: Vec<[f32; 2]> = (0..8)
                        .map(|t| [0.1 * (t as f32) - 0.3, 0.05 * i as f32])
                        .collect();
                    single_trace(mode, 10 + i as u64, &actions, 3)
                })
                .collect();
            for threads in [1, 2, 4] {
                assert_eq!(
                    vector_traces(mode, threads, n),
                    expected,
                    "{mode:?}, {threads} threads"
                );
            }
        }
    }

    #[test]
    fn bad_calls_are_errors_and_change_nothing() {
        let mut vector = VectorEnv::new(point_envs(2, 5), AutoresetMode::NextStep, 2).unwrap();
        assert!(matches!(
            vector.step(&[0.0; 4]),
            Err(VectorError::Env {
                index: 0,
                source: EnvError::NotReset(_)
            })
        ));
        vector.reset(Some(&[Some(1), Some(2)]), None).unwrap();
        let before = vector.observation(1).clone();
        assert!(matches!(
            vector.step(&[0.0; 3]),
            Err(VectorError::ActionsLength { got: 3, .. })
        ));
        let error = vector.step(&[0.0, 0.0, f32::NAN, 0.0]).unwrap_err();
        assert!(
            matches!(error, VectorError::Env { index: 1, .. }),
            "{error}"
        );
        assert_eq!(*vector.observation(1), before);
        assert!(matches!(
            vector.reset(None, Some(&[true])),
            Err(VectorError::Length { got: 1, .. })
        ));
        assert_eq!(
            VectorEnv::new(Vec::new(), AutoresetMode::NextStep, 1).err(),
            Some(VectorError::Empty)
        );
        let mixed = vec![
            Box::new(PointReach::with_max_episode_steps(5)) as Box<dyn GoalEnv>,
            Box::new(PointReach::with_max_episode_steps(6)),
        ];
        assert!(matches!(
            VectorEnv::new(mixed, AutoresetMode::NextStep, 1),
            Err(VectorError::Mismatch { index: 1, .. })
        ));
    }

    #[test]
    fn a_reset_mask_resets_only_the_masked_envs() {
        let mut vector = VectorEnv::new(point_envs(2, 5), AutoresetMode::Disabled, 1).unwrap();
        vector.reset(Some(&[Some(1), Some(2)]), None).unwrap();
        vector.step(&[0.5, 0.5, 0.5, 0.5]).unwrap();
        let moved = vector.observation(1).clone();
        vector
            .reset(Some(&[Some(1), None]), Some(&[true, false]))
            .unwrap();
        assert!(vector.last(0).was_reset && !vector.last(1).was_reset);
        assert_eq!(*vector.observation(1), moved);
        let mut fresh = PointReach::with_max_episode_steps(5);
        let mut observation = GoalObservation::for_spec(fresh.spec());
        fresh
            .reset(&ResetOptions::seeded(1), &mut observation)
            .unwrap();
        assert_eq!(*vector.observation(0), observation);
        // Disabled: an ended episode is not stepped on until a masked reset restarts it.
        for _ in 0..4 {
            vector.step(&[0.1, 0.1, 0.1, 0.1]).unwrap();
        }
        assert!(vector.last(1).truncated && !vector.last(0).truncated);
        assert_eq!(
            vector.step(&[0.0; 4]),
            Err(VectorError::EpisodeEnded { index: 1 })
        );
        vector.reset(None, Some(&[false, true])).unwrap();
        vector.step(&[0.0; 4]).unwrap();
        assert!(vector.last(0).truncated, "env 0 ran its fifth step");
        assert!(!vector.last(1).truncated, "env 1 restarted");
        assert_eq!(
            AutoresetMode::from_name("SAME_STEP"),
            Some(AutoresetMode::SameStep)
        );
        assert_eq!(AutoresetMode::from_name("soon"), None);
    }
}
