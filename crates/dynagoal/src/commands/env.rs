//! `dynagoal env rollout`: replay an action file through an env and print JSON lines.
//!
//! Output format (stable; documented in README.md): one JSON object per line. Line 1 is the
//! state after reset, then one line per step, each with `observation`, `achieved_goal`,
//! `desired_goal`, `reward`, `is_success`, `terminated`, `truncated` (the last four null on the
//! reset line). Floats are printed with the shortest representation that round-trips.

use crate::numbers::{parse_numbers, read_actions};
use anyhow::Context;
use clap::{Args, Subcommand};
use dynagoal_core::{GoalObservation, ResetOptions};
use dynagoal_envs::AssetDir;
use serde::Serialize;
use std::io::{BufWriter, Write};

#[derive(Subcommand)]
pub enum EnvCommand {
    /// Reset an env and apply actions from a file, printing one JSON line per state.
    Rollout(RolloutArgs),
    /// List the environment ids.
    List,
    /// Render an episode of an env (random or given actions) into a GIF, headless.
    Render(super::render::RenderArgs),
}

#[derive(Args)]
pub struct RolloutArgs {
    /// Gymnasium id, e.g. FetchPush-v4.
    #[arg(long)]
    env: String,
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// Object start position X,Y (Fetch tasks with an object), replacing the sampled one.
    #[arg(
        long,
        value_name = "X,Y",
        conflicts_with = "start",
        allow_hyphen_values = true
    )]
    object_xy: Option<String>,
    /// Start position X,Y (the Ant's torso or the PointMaze ball), replacing the sampled one.
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    start: Option<String>,
    /// Goal (X,Y,Z for Fetch, X,Y for mazes), replacing the sampled one.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    goal: Option<String>,
    /// Gymnasium's env keyword arguments as a JSON object, e.g. '{"max_episode_steps": 10}'.
    #[arg(long, value_name = "JSON")]
    env_kwargs: Option<String>,
    /// File with one action a line (space- or comma-separated); `-` reads stdin.
    #[arg(long, value_name = "FILE|-")]
    actions: String,
}

#[derive(Serialize)]
struct Line<'a> {
    observation: &'a [f64],
    achieved_goal: &'a [f64],
    desired_goal: &'a [f64],
    reward: Option<f64>,
    is_success: Option<bool>,
    terminated: Option<bool>,
    truncated: Option<bool>,
}

pub fn run(command: EnvCommand) -> anyhow::Result<()> {
    match command {
        EnvCommand::Rollout(args) => rollout(args),
        EnvCommand::Render(args) => super::render::run(args),
        EnvCommand::List => {
            for id in dynagoal_envs::valid_ids() {
                println!("{id}");
            }
            Ok(())
        }
    }
}

fn rollout(args: RolloutArgs) -> anyhow::Result<()> {
    let kwargs = dynagoal_run::config_file::env_kwargs_arg(args.env_kwargs.as_deref())?;
    let mut env = dynagoal_envs::make_with(&args.env, &kwargs, &AssetDir::locate())?;
    let spec = env.spec().clone();
    let options = ResetOptions {
        seed: Some(args.seed),
        goal: args
            .goal
            .as_deref()
            .map(|g| parse_numbers(g, Some(spec.goal_dim), "--goal"))
            .transpose()?,
        initial_xy: match (&args.object_xy, &args.start) {
            (Some(xy), _) => {
                Some(parse_numbers::<f64>(xy, Some(2), "--object-xy").map(|v| [v[0], v[1]])?)
            }
            (None, Some(xy)) => {
                Some(parse_numbers::<f64>(xy, Some(2), "--start").map(|v| [v[0], v[1]])?)
            }
            (None, None) => None,
        },
    };
    let actions = read_actions(&args.actions, spec.action_dim)?;
    let mut observation = GoalObservation::for_spec(&spec);
    env.reset(&options, &mut observation)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let write_line = |out: &mut BufWriter<_>,
                      observation: &GoalObservation,
                      outcome: Option<dynagoal_core::StepOutcome>|
     -> anyhow::Result<()> {
        let line = Line {
            observation: &observation.observation,
            achieved_goal: &observation.achieved_goal,
            desired_goal: &observation.desired_goal,
            reward: outcome.map(|o| o.reward),
            is_success: outcome.map(|o| o.is_success),
            terminated: outcome.map(|o| o.terminated),
            truncated: outcome.map(|o| o.truncated),
        };
        serde_json::to_writer(&mut *out, &line)?;
        writeln!(out)?;
        Ok(())
    };
    write_line(&mut out, &observation, None)?;
    for (index, action) in actions.iter().enumerate() {
        let outcome = env
            .step(action, &mut observation)
            .with_context(|| format!("action {}", index + 1))?;
        if let Some(warning) = outcome.warning {
            eprintln!("warning: step {}: MuJoCo reported {warning:?}", index + 1);
        }
        write_line(&mut out, &observation, Some(outcome))?;
    }
    out.flush()?;
    Ok(())
}
