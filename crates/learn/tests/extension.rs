//! A throwaway goal source, to show what a new one costs: its code is this one proposer behind
//! the `GoalProposer` seam, and the loop trains with it unchanged. Making it a `--goals` value
//! would add a `GoalSource` variant (with its name and validation) in config.rs and one arm in
//! registry.rs, nothing else in this crate (tests/layering.rs checks that nothing else names a
//! goal source); see ARCHITECTURE.md, "Extending".

use dynagoal_core::point::{self, PointReach};
use dynagoal_core::{GoalEnv, GoalObservation};
use dynagoal_learn::config::{GoalSource, TrainConfig};
use dynagoal_learn::curriculum::{CurriculumContext, EpisodeReport, GoalProposer};
use dynagoal_learn::metrics::CsvSink;
use dynagoal_learn::train::{RunControl, train};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::AtomicBool;

/// Trains every episode on the goal it starts at (a goal reached at the first step), counting
/// what the loop asks of it.
#[derive(Default)]
struct StartGoals {
    proposals: usize,
    outcomes: Vec<EpisodeReport>,
}

impl GoalProposer for StartGoals {
    fn propose(
        &mut self,
        initial: &GoalObservation,
        _context: &CurriculumContext<'_>,
        _rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>> {
        self.proposals += 1;
        Some(initial.achieved_goal.clone())
    }

    fn record_outcome(&mut self, report: &EpisodeReport) {
        self.outcomes.push(*report);
    }

    fn take_epoch_metrics(&mut self) -> Vec<(String, f64)> {
        vec![("start_goals_proposals".into(), self.proposals as f64)]
    }
}

#[test]
fn a_goal_source_written_outside_the_crate_trains_through_the_seam() {
    let mut config: TrainConfig =
        toml::from_str(include_str!("../../../configs/point_reach.toml")).unwrap();
    config.schedule.epochs = 1;
    config.schedule.cycles_per_epoch = 2;
    config.schedule.rollout_threads = 1;
    let env = PointReach::new();
    let resolved = config.resolve(env.spec(), GoalSource::Env, 5).unwrap();
    let run_dir = std::env::temp_dir().join(format!("dynagoal-extension-{}", std::process::id()));
    std::fs::create_dir_all(&run_dir).unwrap();
    let mut proposer = StartGoals::default();
    let metrics_path = run_dir.join("metrics.csv");
    let mut sink = CsvSink::create(&metrics_path).unwrap();
    let stop = AtomicBool::new(false);
    let control = RunControl {
        resume: None,
        config_toml: "",
        stop: &stop,
        coverage: None,
    };
    let envs: Vec<Box<dyn GoalEnv>> = vec![Box::new(env)];
    train(
        &resolved,
        envs,
        &point::REWARD,
        &mut proposer,
        &mut sink,
        &run_dir,
        control,
    )
    .unwrap();
    let metrics = std::fs::read_to_string(&metrics_path).unwrap();
    std::fs::remove_dir_all(&run_dir).unwrap();

    let episodes = 2 * resolved.config.schedule.episodes_per_cycle;
    assert_eq!(proposer.proposals, episodes);
    assert_eq!(proposer.outcomes.len(), episodes);
    assert!(proposer.outcomes.iter().all(|report| report.proposed));
    let mut lines = metrics
        .lines()
        .map(|line| line.split(',').collect::<Vec<_>>());
    let (header, row) = (lines.next().unwrap(), lines.next().unwrap());
    let extra = |name: &str| {
        let column = header.iter().position(|column| *column == name)?;
        row[column].parse::<f64>().ok()
    };
    assert_eq!(extra("start_goals_proposals"), Some(episodes as f64));
    // The loop's own goal diagnostics saw every goal as proposed.
    assert_eq!(extra("goals_proposed_fraction"), Some(1.0));
}
