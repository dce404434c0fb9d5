//! MEGA's parts against the formulas of mrl's code, computed independently here, and the
//! proposer on a small buffer with a real (untrained) agent.

use super::*;
use crate::ddpg::{Ddpg, DdpgConfig};
use crate::policy::Policy;
use crate::replay::{Episode, EpisodeDims};
use rand::SeedableRng;

#[test]
fn density_is_the_gaussian_kernel_density_of_standardised_points() {
    // Five 2-D points with unequal spreads per dimension.
    let samples: Vec<f32> = vec![0.1, 2.0, 0.4, 2.5, -0.3, 1.0, 0.2, 3.0, 0.0, 2.2];
    let (dim, bandwidth, epsilon) = (2, 0.3, 1e-4);
    let density = KernelDensity::fit(samples.clone(), dim, bandwidth, epsilon);

    let rows: Vec<[f64; 2]> = samples
        .chunks(2)
        .map(|r| [f64::from(r[0]), f64::from(r[1])])
        .collect();
    let n = rows.len() as f64;
    let mean: Vec<f64> = (0..2)
        .map(|k| rows.iter().map(|r| r[k]).sum::<f64>() / n)
        .collect();
    // np.std (population) + 1e-4, as mrl's density.py.
    let scale: Vec<f64> = (0..2)
        .map(|k| (rows.iter().map(|r| (r[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt() + 1e-4)
        .collect();
    for (a, b) in density.mean().iter().zip(&mean) {
        assert!((a - b).abs() < 1e-12);
    }
    for (a, b) in density.scale().iter().zip(&scale) {
        assert!((a - b).abs() < 1e-12);
    }
    // log p(z) = log(1/n sum_i N(z; z_i, h^2 I)), by the textbook formula.
    let log_density = |point: [f32; 2]| -> f64 {
        let z: Vec<f64> = (0..2)
            .map(|k| (f64::from(point[k]) - mean[k]) / scale[k])
            .collect();
        let normaliser = (2.0 * std::f64::consts::PI * bandwidth * bandwidth).powf(-1.0);
        let sum: f64 = rows
            .iter()
            .map(|r| {
                let zi: Vec<f64> = (0..2).map(|k| (r[k] - mean[k]) / scale[k]).collect();
                let d2: f64 = (0..2).map(|k| (z[k] - zi[k]).powi(2)).sum();
                normaliser * (-d2 / (2.0 * bandwidth * bandwidth)).exp()
            })
            .sum();
        (sum / n).ln()
    };
    let mut standardized = Vec::new();
    for point in [[0.1_f32, 2.0], [0.25, 2.4], [-0.5, 1.5], [0.6, 3.2]] {
        density.standardize(&point, &mut standardized);
        let ours = density.log_density_standardized(&standardized);
        let expected = log_density(point);
        assert!(
            (ours - expected).abs() < 1e-10,
            "{point:?}: {ours} vs {expected}"
        );
    }
    // A point far from every sample stays finite (log-sum-exp), and is less dense.
    density.standardize(&[50.0, -40.0], &mut standardized);
    let far = density.log_density_standardized(&standardized);
    assert!(far.is_finite() && far < log_density([0.6, 3.2]));

    // fit_scaled standardises with the given statistics, not its own.
    let scaled = KernelDensity::fit_scaled(samples, dim, bandwidth, vec![1.0, 1.0], vec![2.0, 2.0]);
    scaled.standardize(&[3.0, -1.0], &mut standardized);
    assert_eq!(standardized, vec![1.0, -1.0]);
}

fn record_window(cutoff: &mut Cutoff, successes: usize, config: &MegaConfig) {
    for i in 0..config.cutoff_window {
        cutoff.record(i < successes, config);
    }
}

#[test]
fn cutoff_falls_on_success_rises_on_failure_within_its_bounds() {
    let config = MegaConfig::default();
    // Fetch: gamma = 0.98, T = 50 -> floor -(1 - 0.98^40) / 0.02.
    let mut cutoff = Cutoff::new(&config, 0.98, 50);
    let floor = -(1.0 - 0.98_f64.powf(40.0)) / 0.02;
    assert!((cutoff.floor - floor).abs() < 1e-12 && (floor + 27.71).abs() < 0.01);
    let floor = cutoff.floor;
    assert_eq!((cutoff.value, cutoff.lower_bound), (-3.0, -3.0));

    // A window that is not full changes nothing.
    for _ in 0..config.cutoff_window - 1 {
        cutoff.record(true, &config);
    }
    cutoff.adapt(-10.0, &config);
    assert_eq!((cutoff.value, cutoff.lower_bound), (-3.0, -3.0));

    // Full of successes (>= 0.7): the bound follows the lowest Q, the cutoff steps down by 1.
    cutoff.record(true, &config);
    cutoff.adapt(-10.0, &config);
    assert_eq!((cutoff.value, cutoff.lower_bound), (-4.0, -10.0));
    // ... and the window was cleared: a second call does nothing.
    cutoff.adapt(-10.0, &config);
    assert_eq!(cutoff.value, -4.0);

    // 7 of 10 still lowers; 5 of 10 keeps it and keeps the window.
    record_window(&mut cutoff, 7, &config);
    cutoff.adapt(-10.0, &config);
    assert_eq!(cutoff.value, -5.0);
    record_window(&mut cutoff, 5, &config);
    cutoff.adapt(-10.0, &config);
    assert_eq!(cutoff.value, -5.0);
    // The oldest entry leaves: 4 successes in the last 10 (the window stayed full).
    cutoff.record(false, &config);
    cutoff.adapt(-10.0, &config);
    assert_eq!(cutoff.value, -5.0);

    // 3 of 10 (<= 0.3) raises by 1, never above the initial cutoff.
    record_window(&mut cutoff, 3, &config);
    cutoff.adapt(-10.0, &config);
    assert_eq!(cutoff.value, -4.0);
    for _ in 0..3 {
        record_window(&mut cutoff, 0, &config);
        cutoff.adapt(-10.0, &config);
    }
    assert_eq!(cutoff.value, -3.0);

    // Lowering stops at the bound the candidates' Q set (-3.5 here, after a fresh start)...
    let mut fresh = Cutoff::new(&config, 0.98, 50);
    record_window(&mut fresh, 10, &config);
    fresh.adapt(-3.5, &config);
    assert_eq!((fresh.value, fresh.lower_bound), (-3.5, -3.5));
    // ... and the bound never goes below the floor.
    record_window(&mut fresh, 10, &config);
    fresh.adapt(-1000.0, &config);
    assert_eq!(fresh.lower_bound, floor);
    for _ in 0..40 {
        record_window(&mut fresh, 10, &config);
        fresh.adapt(-1000.0, &config);
    }
    assert_eq!(fresh.value, floor);

    // Without discounting the floor is -0.8 T.
    assert_eq!(Cutoff::new(&config, 1.0, 50).floor, -40.0);
}

#[test]
fn alpha_is_one_over_the_clipped_density_gap() {
    // mean log p_dg = 2, mean log p_ag = -3: 1 / max(-3 + 5, 1) = 0.5.
    assert_eq!(omega_alpha(&[1.0, 3.0], &[-2.0, -4.0], -3.0), 0.5);
    // A gap of 3 or less (achieved goals cover the desired ones): alpha = 1.
    assert_eq!(omega_alpha(&[0.0, 0.0], &[-3.0, -3.0], -3.0), 1.0);
    assert_eq!(omega_alpha(&[0.0], &[5.0], -3.0), 1.0);
    // A large gap: alpha small.
    assert_eq!(omega_alpha(&[2.0], &[-101.0], -3.0), 0.01);
}

#[test]
fn choice_is_the_least_dense_viable_candidate_else_the_highest_q() {
    let q = [-1.0_f32, -5.0, -2.0, -10.0];
    let log_density = [0.5, -3.0, 0.1, -9.0];
    // Viable at -3: candidates 0 and 2; 2 is the less dense. The denser non-viable ones lose.
    assert_eq!(choose_candidate(&q, &log_density, -3.0), Some(2));
    // Everything viable: the least dense overall.
    assert_eq!(choose_candidate(&q, &log_density, -20.0), Some(3));
    // Nothing viable: the highest Q.
    assert_eq!(choose_candidate(&q, &log_density, 0.0), Some(0));
    // Exactly at the cutoff counts as viable (mrl drops only Q < cutoff).
    assert_eq!(choose_candidate(&q, &log_density, -5.0), Some(1));
    // Ties go to the first.
    assert_eq!(choose_candidate(&[-1.0, -1.0], &[0.0, 0.0], -3.0), Some(0));
    assert_eq!(choose_candidate(&[], &[], -3.0), None);
}

const T: usize = 10;

/// An agent and a buffer of 2-D "walks" from the origin, each `T` steps in its own direction.
struct Fixture {
    ddpg: Ddpg,
    policy: Policy,
    buffer: ReplayBuffer,
}

impl Fixture {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let dims = EpisodeDims {
            observation_dim: 2,
            goal_dim: 2,
            action_dim: 1,
        };
        let ddpg = Ddpg::new(
            &DdpgConfig {
                hidden: vec![8],
                ..DdpgConfig::default()
            },
            4,
            1,
            rng,
        )
        .unwrap();
        let policy = Policy::new(ddpg.actor_view(), 2, 2);
        let mut buffer = ReplayBuffer::new(dims, T, 40 * T).unwrap();
        let mut episode = Episode::new(dims);
        for _ in 0..40 {
            let angle: f32 = rng.random_range(0.0..std::f32::consts::TAU);
            let at = |t: usize| [angle.cos() * t as f32 * 0.1, angle.sin() * t as f32 * 0.1];
            episode.begin(&at(0), &at(0), &[1.0_f32, 1.0]).unwrap();
            for t in 1..=T {
                episode
                    .push_step(&[0.0], &at(t), &at(t), &[1.0_f32, 1.0], false)
                    .unwrap();
            }
            buffer.store(&episode).unwrap();
        }
        Self {
            ddpg,
            policy,
            buffer,
        }
    }

    fn context(&self) -> CurriculumContext<'_> {
        CurriculumContext {
            buffer: &self.buffer,
            policy: &self.policy,
            goal_values: self.ddpg.goal_values(&self.policy),
            env_steps: (40 * T) as u64,
            epoch: 0,
        }
    }
}

fn initial() -> GoalObservation {
    GoalObservation {
        observation: vec![0.0, 0.0],
        achieved_goal: vec![0.0, 0.0],
        desired_goal: vec![1.0, 1.0],
    }
}

#[test]
fn mega_proposes_the_rarest_reachable_achieved_goal_and_resumes_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let fixture = Fixture::new(&mut rng);
    let context = fixture.context();
    let config = MegaConfig {
        density_samples: 200,
        // Every untrained Q counts as reachable, so the choice is the density's alone.
        initial_cutoff: -1e9,
        lowest_cutoff_horizon_fraction: 1e9,
        ..MegaConfig::default()
    };
    let mut mega = MegaGoals::new(config.clone(), Variant::Mega, 2, 0.98, T);
    assert_eq!(
        mega.propose(&initial(), &context, &mut rng),
        None,
        "no goal before the first density fit"
    );
    mega.after_cycle(&context, &mut rng);
    let density = mega.density().expect("fitted").clone();

    // The proposal is the least dense of the candidates it drew: redraw them with a copy of the
    // RNG and score them here.
    let mut replay_rng = rng.clone();
    let goal = mega
        .propose(&initial(), &context, &mut rng)
        .expect("a goal");
    let mut candidates = StateSample::default();
    fixture
        .buffer
        .sample_states(config.candidates, &mut replay_rng, &mut candidates)
        .unwrap();
    let mut z = Vec::new();
    let rarest = candidates
        .achieved_goals
        .chunks(2)
        .map(|g| {
            density.standardize(g, &mut z);
            (density.log_density_standardized(&z), g)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap()
        .1;
    assert_eq!(goal, vec![f64::from(rarest[0]), f64::from(rarest[1])]);
    // The walks spread outward, so the rarest achieved goal lies on their outer end.
    assert!(
        goal.iter().map(|v| v * v).sum::<f64>().sqrt() > 0.5,
        "{goal:?}"
    );

    // A snapshot proposes without counting or moving anything.
    let before = mega.take_epoch_metrics();
    let snapshot = mega.snapshot(&initial(), &context, 5, &mut ChaCha8Rng::seed_from_u64(9));
    assert_eq!(snapshot.len(), 5);
    let after = mega.take_epoch_metrics();
    assert_eq!(before[0], after[0], "the cutoff is unchanged");
    assert!(
        after[2].1.is_nan(),
        "snapshot goals are not counted as proposals"
    );

    // Save, restore into a fresh proposer, and both continue identically.
    for i in 0..12 {
        mega.record_outcome(&EpisodeReport {
            proposed: true,
            reached_once: i % 2 == 0,
            final_success: false,
        });
    }
    let mut restored = MegaGoals::new(config, Variant::Mega, 2, 0.98, T);
    restored.load_state(mega.save_state()).unwrap();
    assert_eq!(restored.density(), mega.density());
    assert_eq!(restored.cutoff(), mega.cutoff());
    let mut rng_copy = rng.clone();
    for _ in 0..3 {
        assert_eq!(
            restored.propose(&initial(), &context, &mut rng_copy),
            mega.propose(&initial(), &context, &mut rng)
        );
    }
    let without_times = |metrics: Vec<(String, f64)>| {
        metrics
            .into_iter()
            .filter(|(name, _)| !name.ends_with("_time_s"))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        without_times(restored.take_epoch_metrics()),
        without_times(mega.take_epoch_metrics())
    );
}

#[test]
fn omega_keeps_the_env_goal_with_probability_alpha() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let fixture = Fixture::new(&mut rng);
    let context = fixture.context();
    let config = MegaConfig {
        density_samples: 200,
        alpha_desired_goal_samples: 50,
        alpha_refit_every: 1,
        initial_cutoff: -1e9,
        ..MegaConfig::default()
    };
    let omega_with_env_goal = |desired_goal: Vec<f64>, rng: &mut ChaCha8Rng| {
        let mut omega = MegaGoals::new(config.clone(), Variant::Omega, 2, 0.98, T);
        assert_eq!(omega.alpha(), 0.0, "mrl starts at alpha = 0: always MEGA");
        let initial = GoalObservation {
            desired_goal,
            ..initial()
        };
        // The first episodes keep the env's goal (no density yet) and show OMEGA the env's goals.
        for _ in 0..5 {
            assert_eq!(omega.propose(&initial, &context, rng), None);
        }
        omega.after_cycle(&context, rng);
        (omega, initial)
    };
    // The env's goal (1, 1) lies outside every achieved goal: a large gap, a small alpha.
    let (mut omega, far) = omega_with_env_goal(vec![1.0, 1.0], &mut rng);
    let alpha = omega.alpha();
    assert!(alpha > 0.0 && alpha < 0.2, "{alpha}");
    omega.take_epoch_metrics();
    let episodes = 2000;
    for _ in 0..episodes {
        omega.propose(&far, &context, &mut rng);
    }
    let metrics = omega.take_epoch_metrics();
    let kept = metrics
        .iter()
        .find(|(name, _)| name == "omega_kept_env_goal")
        .unwrap()
        .1;
    // Binomial(2000, alpha): within 4 standard deviations.
    let tolerance = 4.0 * (alpha * (1.0 - alpha) / episodes as f64).sqrt();
    assert!(
        (kept - alpha).abs() < tolerance,
        "kept {kept}, alpha {alpha}"
    );

    // An env goal at the walks' common start is well covered: alpha = 1, although every goal
    // the buffer stores is (1, 1): alpha compares with the env's goals, not the trained ones.
    let (near, _) = omega_with_env_goal(vec![0.0, 0.0], &mut rng);
    assert_eq!(near.alpha(), 1.0);

    // The env goals are part of the checkpoint.
    let mut restored = MegaGoals::new(config.clone(), Variant::Omega, 2, 0.98, T);
    restored.load_state(omega.save_state()).unwrap();
    let mut rng_copy = rng.clone();
    restored.after_cycle(&context, &mut rng_copy);
    omega.after_cycle(&context, &mut rng);
    assert_eq!(restored.alpha(), omega.alpha());
}

#[test]
fn config_errors_name_the_field() {
    let error = MegaConfig {
        cutoff_raise_at: 0.8,
        ..MegaConfig::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(error.starts_with("mega.cutoff_raise_at = 0.8"), "{error}");
    assert!(MegaConfig::default().validate().is_ok());
}
