//! The one place names become components: an [`Algorithm`] becomes an agent ([`build_agent`]),
//! a [`GoalSource`] a goal proposer ([`build_proposer`]). Above the components and the config,
//! below the training loop.

use crate::agent::{Agent, AgentError};
use crate::config::{Algorithm, GoalSource, ResolvedConfig};
use crate::curriculum::ddf::DdfGoals;
use crate::curriculum::{EnvGoals, GoalProposer, mega};
use crate::ddpg::{Ddpg, DdpgAgent};
use crate::policy::Exploration;
use crate::sac::SoftActorCritic;
use dynagoal_core::EnvSpec;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The agent `config.config.agent.algo` names, for `spec`'s dimensions, initialised from `rng`,
/// on the config's kernel.
pub fn build_agent(
    config: &ResolvedConfig,
    spec: &EnvSpec,
    rng: &mut ChaCha8Rng,
) -> Result<Box<dyn Agent>, AgentError> {
    let input_dim = config
        .config
        .agent
        .policy_input
        .width(spec.observation_dim, spec.goal_dim);
    let derived = &config.derived;
    let discount = derived.discount as f32;
    let target_clip = (
        derived
            .target_clip_low
            .map_or(f32::NEG_INFINITY, |v| v as f32),
        derived.target_clip_high.map_or(f32::INFINITY, |v| v as f32),
    );
    let mut agent: Box<dyn Agent> = match config.config.agent.algo {
        Algorithm::Ddpg => {
            let ddpg = Ddpg::new(&config.config.ddpg, input_dim, spec.action_dim, rng)?;
            let agent_config = &config.config.agent;
            Box::new(DdpgAgent {
                ddpg,
                discount,
                target_clip,
                exploration: Exploration::NoisyDeterministic {
                    gaussian_noise: agent_config.gaussian_noise,
                    random_action_probability: agent_config.random_action_probability,
                    action_bound: config.config.ddpg.max_action,
                },
            })
        }
        Algorithm::Sac => Box::new(
            SoftActorCritic::sac(
                &config.config.sac,
                input_dim,
                spec.action_dim,
                discount,
                rng,
            )?
            .with_target_clip(target_clip),
        ),
        Algorithm::Tqc => Box::new(
            SoftActorCritic::tqc(
                &config.config.sac,
                &config.config.tqc,
                input_dim,
                spec.action_dim,
                discount,
                rng,
            )?
            .with_target_clip(target_clip),
        ),
    };
    agent.set_kernel(derived.nn_kernel)?;
    Ok(agent)
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CurriculumError {
    #[error(
        "--goals ddf needs derived.ddf_bins in the resolved config; resolve the config with --goals ddf"
    )]
    MissingDdfBins,
    #[error(transparent)]
    Kernel(#[from] crate::nn::NnError),
}

/// The proposer of `config.goals`. `run_dir` receives a proposer's own diagnostics files.
pub fn build_proposer(
    config: &ResolvedConfig,
    run_dir: &Path,
) -> Result<Box<dyn GoalProposer>, CurriculumError> {
    let derived = &config.derived;
    Ok(match config.goals {
        GoalSource::Env => Box::new(EnvGoals),
        GoalSource::Ddf => Box::new(
            DdfGoals::new(
                config.config.ddf.clone(),
                derived
                    .ddf_bins
                    .clone()
                    .ok_or(CurriculumError::MissingDdfBins)?,
                derived.observation_dim,
                derived.goal_dim,
                run_dir.to_path_buf(),
            )
            .with_kernel(derived.nn_kernel)?,
        ),
        GoalSource::Mega => mega_goals(config, mega::Variant::Mega),
        GoalSource::Omega => mega_goals(config, mega::Variant::Omega),
    })
}

fn mega_goals(config: &ResolvedConfig, variant: mega::Variant) -> Box<dyn GoalProposer> {
    let derived = &config.derived;
    Box::new(mega::MegaGoals::new(
        config.config.mega.clone(),
        variant,
        derived.goal_dim,
        derived.discount,
        derived.max_episode_steps,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;
    use dynagoal_core::GoalEnv;
    use dynagoal_core::point::PointReach;

    #[test]
    fn every_goal_source_builds_its_proposer_and_a_missing_input_is_an_error() {
        let spec = PointReach::new().spec().clone();
        for goals in GoalSource::ALL {
            let resolved = TrainConfig::default().resolve(&spec, goals, 0).unwrap();
            assert!(build_proposer(&resolved, &std::env::temp_dir()).is_ok());
            // The name is the one configs and run directories use.
            let toml = toml::to_string(&resolved).unwrap();
            assert!(toml.contains(&format!("goals = \"{}\"", goals.name())));
        }
        let mut ddf = TrainConfig::default()
            .resolve(&spec, GoalSource::Ddf, 0)
            .unwrap();
        ddf.derived.ddf_bins = None;
        assert_eq!(
            build_proposer(&ddf, &std::env::temp_dir()).err(),
            Some(CurriculumError::MissingDdfBins)
        );
    }
}
