//! `dynagoal eval RUN_DIR`: a saved policy on the env's own goals, with the success rate's 95%
//! Wilson interval, mean return and mean final goal distance; optionally a video of the episodes.

use crate::commands::train::read_resolved;
use crate::video::{FrameArgs, VideoRecorder, caption};
use anyhow::bail;
use clap::Args;
use dynagoal_envs::AssetDir;
use dynagoal_learn::evaluation::{EvaluationSummary, evaluate_episodes};
use dynagoal_learn::policy::Policy;
use dynagoal_learn::train::POLICY_FILE;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args)]
pub struct EvalArgs {
    /// A run directory written by `dynagoal train`.
    run_dir: PathBuf,
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of the evaluation episodes' goals.
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    json: bool,
    /// Render the episodes into FILE.gif (or FILE.mp4 with ffmpeg), headless, captioned with the
    /// episode and whether its goal is reached.
    #[arg(long, value_name = "FILE")]
    video: Option<PathBuf>,
    #[command(flatten)]
    frame: FrameArgs,
}

#[derive(Serialize)]
struct JsonReport<'a> {
    env_id: &'a str,
    seed: u64,
    #[serde(flatten)]
    summary: &'a EvaluationSummary,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let (resolved, _) = read_resolved(&args.run_dir)?;
    let env_id = resolved.env_id.as_str();
    let policy = Policy::load(&args.run_dir.join(POLICY_FILE), env_id)?;
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let assets = AssetDir::locate();
    let results = match &args.video {
        None => {
            let mut env = dynagoal_envs::make(env_id, &assets)?;
            evaluate_episodes(&policy, env.as_mut(), args.episodes, args.seed, |_, _| {})?
        }
        Some(path) => {
            let mut env = dynagoal_envs::make_renderable(env_id, &assets)?;
            let dt = env.spec().dt;
            let mut recorder = VideoRecorder::create(path, &args.frame, dt, env.as_mut())?;
            let mut failure = None;
            let results = evaluate_episodes(
                &policy,
                env.as_mut(),
                args.episodes,
                args.seed,
                |env, at| {
                    let last = at.outcome.is_some_and(|o| o.terminated || o.truncated);
                    if failure.is_some() || !args.frame.keeps(at.step, last) {
                        return;
                    }
                    let title =
                        format!("{env_id}  episode {} of {}", at.episode + 1, args.episodes);
                    let text = caption(&title, at.step, at.outcome.map(|o| o.is_success));
                    failure = recorder.record(env, &text).err();
                },
            )?;
            if let Some(error) = failure {
                return Err(error);
            }
            let frames = recorder.finish()?;
            if !args.json {
                println!("wrote {} ({frames} frames)", path.display());
            }
            results
        }
    };
    let summary = EvaluationSummary::from_episodes(&results);
    if args.json {
        let report = JsonReport {
            env_id,
            seed: args.seed,
            summary: &summary,
        };
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let [low, high] = summary.success_interval_95;
        println!(
            "{env_id}: success rate {:.3} (95% CI {low:.3}-{high:.3}, Wilson) over {} episodes; \
             mean return {:.2}, mean final goal distance {:.4} (env goals, deterministic policy)",
            summary.success_rate,
            summary.episodes,
            summary.mean_return,
            summary.mean_final_goal_distance
        );
    }
    Ok(())
}
