//! `dynagoal eval RUN_DIR`: a saved policy on the env's own goals (the run's env kwargs, or
//! others of the same sizes), with the success rate's 95% Wilson interval, mean return and mean
//! final goal distance; optionally a video of the episodes. Both paths run the training loop's
//! episode runner ([`dynagoal_learn::evaluation`]) with the same reset seeds.

use crate::video::{FrameArgs, VideoRecorder, caption};
use anyhow::bail;
use clap::Args;
use dynagoal_core::{CoveragePlan, EnvSpec};
use dynagoal_envs::AssetDir;
use dynagoal_learn::config::ResolvedConfig;
use dynagoal_learn::coverage::evaluate_coverage;
use dynagoal_learn::evaluation::evaluate;
use dynagoal_learn::evaluation::{
    EvaluationActions, EvaluationSummary, evaluate_episodes, reset_seeds,
};
use dynagoal_learn::policy::{ActorHead, Policy};
use dynagoal_learn::tensor_file::Integrity;
use dynagoal_learn::train::POLICY_FILE;
use dynagoal_run::{config_file, read_resolved};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args)]
pub struct EvalArgs {
    /// A run directory written by `dynagoal train`.
    run_dir: PathBuf,
    #[arg(long, default_value_t = 100, allow_negative_numbers = true)]
    episodes: usize,
    /// Seed of the evaluation episodes' goals.
    #[arg(long, default_value_t = 12345, allow_negative_numbers = true)]
    seed: u64,
    /// Env keyword arguments (JSON) over the run's own (from its config.toml), e.g. another
    /// maze_map of the same size class.
    #[arg(long, value_name = "JSON")]
    env_kwargs: Option<String>,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    json: bool,
    /// Sample a SAC or TQC actor's squashed Gaussian at every step (stable-baselines3's
    /// `deterministic=False`: the training episodes' actions) instead of acting by its mean;
    /// the draws come from --seed, so the result is reproducible.
    #[arg(long)]
    stochastic: bool,
    /// Render the episodes into FILE.gif (or FILE.mp4 with ffmpeg), headless, captioned with the
    /// episode and whether its goal is reached.
    #[arg(long, value_name = "FILE")]
    video: Option<PathBuf>,
    #[command(flatten)]
    frame: FrameArgs,
    /// Coverage instead of the env's goals (mazes): from a fixed start to a K x K grid of goals
    /// in every free cell; success per goal, the mean over all and over the far region.
    #[arg(long, conflicts_with_all = ["video", "episodes"])]
    coverage: bool,
    /// Coverage grid points per cell side (K); default: the run's coverage.points_per_cell_side.
    #[arg(
        long,
        value_name = "K",
        requires = "coverage",
        allow_negative_numbers = true
    )]
    points_per_cell_side: Option<usize>,
    /// Coverage start X,Y; default: the run's coverage.start, else the map's "r" cell.
    #[arg(
        long,
        value_name = "X,Y",
        requires = "coverage",
        allow_hyphen_values = true
    )]
    start: Option<String>,
}

#[derive(Serialize)]
struct CoverageReport<'a> {
    env_id: &'a str,
    points: usize,
    points_per_cell_side: usize,
    coverage: f64,
    coverage_far: f64,
    far_points: usize,
    actions: &'static str,
    plan: &'a CoveragePlan,
    successes: &'a [bool],
}

/// `eval --coverage`: the coverage plan of the run's maze, evaluated once on two envs.
fn run_coverage(
    args: &EvalArgs,
    resolved: &ResolvedConfig,
    policy: &Policy,
    kwargs: &dynagoal_core::EnvKwargs,
    assets: &AssetDir,
    actions: EvaluationActions,
) -> anyhow::Result<()> {
    let env_id = resolved.env_id.as_str();
    let side = args
        .points_per_cell_side
        .unwrap_or(resolved.config.coverage.points_per_cell_side);
    let start = match &args.start {
        Some(text) => {
            let xy = crate::numbers::parse_numbers::<f64>(text, Some(2), "--start")?;
            Some([xy[0], xy[1]])
        }
        None => resolved.config.coverage.start,
    };
    let plan = dynagoal_envs::coverage::coverage_plan(env_id, kwargs, side, start)?;
    let mut envs = (0..2)
        .map(|_| dynagoal_envs::make_with(env_id, kwargs, assets))
        .collect::<Result<Vec<_>, _>>()?;
    let result = evaluate_coverage(policy, &mut envs, &plan, args.seed, actions)?;
    let far_points = plan.points.iter().filter(|point| point.far).count();
    if args.json {
        let report = CoverageReport {
            env_id,
            points: plan.points.len(),
            points_per_cell_side: side,
            coverage: result.coverage,
            coverage_far: result.far_coverage,
            far_points,
            actions: actions.name(),
            plan: &plan,
            successes: &result.successes,
        };
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let reached = result.successes.iter().filter(|&&success| success).count();
        println!(
            "{env_id}: coverage {:.3} ({reached} of {} goals, {side} x {side} per free cell, \
             from {:?}); far region {:.3} of {far_points} goals ({} actions)",
            result.coverage,
            plan.points.len(),
            plan.points
                .first()
                .map(|point| point.start)
                .unwrap_or_default(),
            result.far_coverage,
            actions.name(),
        );
    }
    Ok(())
}

#[derive(Serialize)]
struct JsonReport<'a> {
    env_id: &'a str,
    seed: u64,
    actions: &'static str,
    #[serde(flatten)]
    summary: &'a EvaluationSummary,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let (resolved, _) = read_resolved(&args.run_dir)?;
    let env_id = resolved.env_id.as_str();
    let policy_path = args.run_dir.join(POLICY_FILE);
    let (policy, integrity) = Policy::load(&policy_path, env_id)?;
    if integrity == Integrity::Unchecked {
        eprintln!(
            "warning: {} predates policy checksums (format version 1): its data cannot be verified",
            policy_path.display()
        );
    }
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let actions = if args.stochastic {
        if policy.head() == ActorHead::Deterministic {
            bail!(
                "--stochastic samples a SAC or TQC actor's Gaussian, but {} holds a deterministic \
                 (DDPG) actor, which has nothing to sample; drop --stochastic",
                policy_path.display()
            );
        }
        // Its own stream: the draws must not follow the reset seeds.
        EvaluationActions::Sampled {
            seed: dynagoal_core::SeedTree::new(args.seed).derive_seed("evaluate/actions"),
        }
    } else {
        EvaluationActions::Deterministic
    };
    let mut kwargs = resolved.config.env.clone();
    if let Some(json) = &args.env_kwargs {
        kwargs = kwargs.overlaid_with(&config_file::parse_env_kwargs(json)?);
    }
    let assets = AssetDir::locate();
    let check_sizes = |spec: &EnvSpec| {
        let derived = &resolved.derived;
        if (spec.observation_dim, spec.goal_dim, spec.action_dim)
            != (
                derived.observation_dim,
                derived.goal_dim,
                derived.action_dim,
            )
        {
            bail!(
                "--env-kwargs give {env_id} other observation, goal or action sizes than the \
                 policy was trained on"
            );
        }
        Ok(())
    };
    if args.coverage {
        return run_coverage(&args, &resolved, &policy, &kwargs, &assets, actions);
    }
    let results = match &args.video {
        None => {
            let env = dynagoal_envs::make_with(env_id, &kwargs, &assets)?;
            check_sizes(env.spec())?;
            evaluate(&policy, vec![env], args.episodes, args.seed, actions)?.episodes
        }
        Some(path) => {
            let mut env = dynagoal_envs::make_renderable_with(env_id, &kwargs, &assets)?;
            check_sizes(env.spec())?;
            let dt = env.spec().dt;
            let mut recorder = VideoRecorder::create(path, &args.frame, dt, env.as_mut())?;
            let mut failure = None;
            let results = evaluate_episodes(
                &policy,
                env.as_mut(),
                0..args.episodes,
                reset_seeds(args.seed),
                actions,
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
            actions: actions.name(),
            summary: &summary,
        };
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let [low, high] = summary.success_interval_95;
        println!(
            "{env_id}: success rate {:.3} (95% CI {low:.3}-{high:.3}, Wilson) over {} episodes; \
             mean return {:.2}, mean goal distance {:.4} at the start and {:.4} at the end (env \
             goals, {} actions)",
            summary.success_rate,
            summary.episodes,
            summary.mean_return,
            summary.mean_initial_goal_distance,
            summary.mean_final_goal_distance,
            actions.name(),
        );
        if summary.terminated_without_success > 0 {
            println!(
                "{} of {} episodes were ended by the env away from the goal (terminated without \
                 success, e.g. an Ant that flipped)",
                summary.terminated_without_success, summary.episodes
            );
        }
    }
    Ok(())
}
