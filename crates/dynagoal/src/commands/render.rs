//! `dynagoal env render`: one episode of an env without a policy (seeded random actions, or an
//! action file) rendered headlessly into a video.

use crate::numbers::read_actions;
use crate::video::{FrameArgs, VideoRecorder, caption};
use anyhow::{Context, bail};
use clap::Args;
use dynagoal_core::{GoalObservation, ResetOptions, SeedTree};
use dynagoal_envs::AssetDir;
use rand::Rng;
use std::path::PathBuf;

#[derive(Args)]
pub struct RenderArgs {
    /// Gymnasium id, e.g. FetchPush-v4 or AntMaze_UMaze-v5.
    #[arg(long)]
    env: String,
    /// Reset seed (goal and start), and seed of the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One action a line (as `env rollout` reads them), `-` for stdin; default: uniform random
    /// actions for one episode.
    #[arg(long, value_name = "FILE|-")]
    actions: Option<String>,
    /// The video to write: FILE.gif, or FILE.mp4 with ffmpeg on PATH.
    #[arg(long, value_name = "FILE")]
    video: PathBuf,
    #[command(flatten)]
    frame: FrameArgs,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let mut env = dynagoal_envs::make_renderable(&args.env, &AssetDir::locate())?;
    let spec = env.spec().clone();
    let actions = match &args.actions {
        Some(source) => read_actions(source, spec.action_dim)?,
        None => {
            let mut rng = SeedTree::new(args.seed).rng("render/actions");
            (0..spec.max_episode_steps)
                .map(|_| {
                    (0..spec.action_dim)
                        .map(|_| rng.random_range(spec.action_low..=spec.action_high))
                        .collect()
                })
                .collect()
        }
    };
    if actions.is_empty() {
        bail!("no actions to render");
    }
    let mut observation = GoalObservation::for_spec(&spec);
    env.reset(&ResetOptions::seeded(args.seed), &mut observation)?;
    let mut recorder = VideoRecorder::create(&args.video, &args.frame, spec.dt, env.as_mut())?;
    let title = format!("{}  seed {}", args.env, args.seed);
    recorder.record(env.as_mut(), &caption(&title, 0, None))?;
    for (index, action) in actions.iter().enumerate() {
        let outcome = env
            .step(action, &mut observation)
            .with_context(|| format!("action {}", index + 1))?;
        let last = index + 1 == actions.len() || outcome.terminated;
        if args.frame.keeps(index + 1, last) {
            recorder.record(
                env.as_mut(),
                &caption(&title, index + 1, Some(outcome.is_success)),
            )?;
        }
        if outcome.terminated {
            break;
        }
    }
    let frames = recorder.finish()?;
    println!("wrote {} ({frames} frames)", args.video.display());
    Ok(())
}
