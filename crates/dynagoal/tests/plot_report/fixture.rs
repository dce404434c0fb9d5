//! Synthetic run directories with known numbers, shared by `tests/plot_report.rs` and the unit
//! tests of `dynagoal plot` / `dynagoal report` (which include this file by path).
//!
//! Two envs x two goal methods x two seeds. Epoch `i` (0-based row) has
//! `env_steps = (i + 1) * env_steps_per_epoch` and
//! `wall_time_s = (i + 1) * epoch_seconds * (1 + 0.2 * seed)`.
//! One FetchPush-v4/ddf seed stops after 4 epochs (the other has 5), so that group's curve and
//! final success use the 4 epochs both seeds have. A third env sits 4 levels deep, below the search
//! depth, and must never show up.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub struct FixtureRun {
    /// Path below the fixture root.
    pub subdir: &'static str,
    pub env_id: &'static str,
    pub goals: &'static str,
    pub seed: u64,
    pub env_steps_per_epoch: u64,
    pub epoch_seconds: f64,
    pub test_success: &'static [f64],
}

pub const RUNS: [FixtureRun; 9] = [
    run(
        "reach/FetchReach-v4__env__seed0",
        "FetchReach-v4",
        "env",
        0,
        1000,
        60.0,
        &[0.2, 0.5, 0.8, 0.9, 1.0],
    ),
    run(
        "reach/FetchReach-v4__env__seed1",
        "FetchReach-v4",
        "env",
        1,
        1000,
        60.0,
        &[0.1, 0.4, 0.6, 0.8, 0.9],
    ),
    run(
        "reach/FetchReach-v4__ddf__seed0",
        "FetchReach-v4",
        "ddf",
        0,
        1000,
        72.0,
        &[0.3, 0.6, 0.9, 1.0, 1.0],
    ),
    run(
        "reach/FetchReach-v4__ddf__seed1",
        "FetchReach-v4",
        "ddf",
        1,
        1000,
        72.0,
        &[0.5, 0.7, 0.9, 0.9, 1.0],
    ),
    run(
        "FetchPush-v4__env__seed0",
        "FetchPush-v4",
        "env",
        0,
        5000,
        120.0,
        &[0.0, 0.1, 0.2, 0.4, 0.6],
    ),
    run(
        "FetchPush-v4__env__seed1",
        "FetchPush-v4",
        "env",
        1,
        5000,
        120.0,
        &[0.0, 0.0, 0.1, 0.3, 0.4],
    ),
    run(
        "push/ddf/FetchPush-v4__ddf__seed0",
        "FetchPush-v4",
        "ddf",
        0,
        5000,
        120.0,
        &[0.1, 0.3, 0.5, 0.7, 0.9],
    ),
    run(
        "push/ddf/FetchPush-v4__ddf__seed1",
        "FetchPush-v4",
        "ddf",
        1,
        5000,
        120.0,
        &[0.2, 0.4, 0.6, 0.8],
    ),
    run(
        "too/deep/for/Hidden-v0__env__seed0",
        "Hidden-v0",
        "env",
        0,
        10,
        1.0,
        &[1.0],
    ),
];

const fn run(
    subdir: &'static str,
    env_id: &'static str,
    goals: &'static str,
    seed: u64,
    env_steps_per_epoch: u64,
    epoch_seconds: f64,
    test_success: &'static [f64],
) -> FixtureRun {
    FixtureRun {
        subdir,
        env_id,
        goals,
        seed,
        env_steps_per_epoch,
        epoch_seconds,
        test_success,
    }
}

/// The report's table rows for the runs above, computed by hand. With two seeds a percentile
/// bootstrap of the mean resamples {a, a}, {a, b}, {b, b} with probabilities 1/4, 1/2, 1/4, so its
/// 95% interval is exactly [min, max]; the IQM of two values is their mean.
/// - final test success at the last common epoch, e.g. Push/ddf at row 3: 0.7 and 0.8 -> 0.75
///   [0.7, 0.8]; Reach/env at row 4: 1.0 and 0.9 -> 0.95 [0.9, 1.0].
/// - area under curve over the common epochs, e.g. Push/ddf: (0.1 + 0.3 + 0.5 + 0.7) / 4 = 0.4
///   and (0.2 + 0.4 + 0.6 + 0.8) / 4 = 0.5; Push/env (5 epochs): 0.26 and 0.16.
/// - steps to 50%: Reach/env reaches 0.5 at rows 1 and 2: 2000 and 3000 -> 2500 [2000, 3000];
///   Push/env only seed 0, at row 4: 25000 (1/2). Steps to 90%: Push/ddf only seed 0 (25000).
/// - wall time: Push/ddf 5 * 120 = 600 s and 4 * 120 * 1.2 = 576 s, mean 588 s = 9.8 min;
///   Reach/ddf 5 * 72 = 360 and 432, mean 396 s = 6.6 min.
pub const REPORT_HEADER: &str = "| method | seeds | epochs | final test success | final test success, IQM | area under curve | env steps to 50% | env steps to 90% | wall time |";
pub const REPORT_PUSH_ROWS: [&str; 2] = [
    "| ddf | 2 | 4 (runs: 4–5) | 0.750 [0.700, 0.800] | 0.750 [0.700, 0.800] | 0.450 [0.400, 0.500] | 15,000 [15,000, 15,000] (2/2 seeds) | 25,000 (1/2 seeds) | 9.8 min |",
    "| env | 2 | 5 | 0.500 [0.400, 0.600] | 0.500 [0.400, 0.600] | 0.210 [0.160, 0.260] | 25,000 (1/2 seeds) | — (0/2 seeds) | 11.0 min |",
];
pub const REPORT_REACH_ROWS: [&str; 2] = [
    "| ddf | 2 | 5 | 1.000 [1.000, 1.000] | 1.000 [1.000, 1.000] | 0.780 [0.760, 0.800] | 1,500 [1,000, 2,000] (2/2 seeds) | 3,000 [3,000, 3,000] (2/2 seeds) | 6.6 min |",
    "| env | 2 | 5 | 0.950 [0.900, 1.000] | 0.950 [0.900, 1.000] | 0.620 [0.560, 0.680] | 2,500 [2,000, 3,000] (2/2 seeds) | 4,500 [4,000, 5,000] (2/2 seeds) | 5.5 min |",
];

/// A fresh, empty directory under the system temp dir.
pub fn temp_dir(label: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "dynagoal-plot-report-{label}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes every run of [`RUNS`] below `root`, plus a directory that is not a run.
pub fn write_runs(root: &Path) {
    for fixture in &RUNS {
        write_run(&root.join(fixture.subdir), fixture);
    }
    std::fs::create_dir_all(root.join("notes")).unwrap();
    std::fs::write(root.join("notes/readme.txt"), "not a run\n").unwrap();
}

pub fn write_run(dir: &Path, fixture: &FixtureRun) {
    std::fs::create_dir_all(dir).unwrap();
    // Tables and keys the readers must ignore, as in a real resolved config.
    let config = format!(
        "env_id = \"{}\"\ngoals = \"{}\"\nseed = {}\n\n[config.ddpg]\nhidden = [256, 256]\n\n[derived]\ndiscount = 0.98\n",
        fixture.env_id, fixture.goals, fixture.seed
    );
    std::fs::write(dir.join("config.toml"), config).unwrap();
    // The ddf runs put test_success elsewhere and add ddf_* columns: readers look columns up by name.
    let ddf = fixture.goals == "ddf";
    let mut metrics = if ddf {
        "epoch,env_steps,wall_time_s,train_success,critic_loss,actor_loss,mean_q,env_steps_per_s,sim_warnings,ddf_loss,test_success,ddf_goals\n".to_string()
    } else {
        "epoch,env_steps,wall_time_s,train_success,test_success,critic_loss,actor_loss,mean_q,env_steps_per_s,sim_warnings\n".to_string()
    };
    for (epoch, success) in fixture.test_success.iter().enumerate() {
        let env_steps = (epoch as u64 + 1) * fixture.env_steps_per_epoch;
        let wall_time_s =
            (epoch as f64 + 1.0) * fixture.epoch_seconds * (1.0 + 0.2 * fixture.seed as f64);
        if ddf {
            metrics += &format!(
                "{epoch},{env_steps},{wall_time_s:.3},0.5,0.01,0.3,-1.5,500.0,0,NaN,{success},64\n"
            );
        } else {
            metrics += &format!(
                "{epoch},{env_steps},{wall_time_s:.3},0.5,{success},0.01,0.3,-1.5,500.0,0\n"
            );
        }
    }
    std::fs::write(dir.join("metrics.csv"), metrics).unwrap();
}

/// Writes `goals.csv` into `dir`: snapshots at epochs 0, 10 and 20, each with the initial
/// gripper and object rows and five proposed goals; `z` empty when `three_d` is false.
pub fn write_goals_csv(dir: &Path, three_d: bool) {
    std::fs::create_dir_all(dir).unwrap();
    let mut text = "epoch,env_steps,kind,x,y,z\n".to_string();
    let z = |value: f64| {
        if three_d {
            format!("{value}")
        } else {
            String::new()
        }
    };
    for (snapshot, epoch) in [0u64, 10, 20].into_iter().enumerate() {
        let env_steps = (epoch + 1) * 5000;
        text += &format!(
            "{epoch},{env_steps},initial_gripper,1.34,0.75,{}\n",
            z(0.53)
        );
        text += &format!(
            "{epoch},{env_steps},initial_achieved_goal,1.3,0.8,{}\n",
            z(0.42)
        );
        for goal in 0..5 {
            let spread = 0.02 * (snapshot as f64 + 1.0);
            let x = 1.3 + spread * (goal as f64 - 2.0);
            let y = 0.8 + spread * ((goal % 2) as f64 - 0.5);
            text += &format!(
                "{epoch},{env_steps},proposed_goal,{x:.4},{y:.4},{}\n",
                z(0.42 + 0.01 * goal as f64)
            );
        }
    }
    std::fs::write(dir.join("goals.csv"), text).unwrap();
}

/// The pixel size of a PNG file, decoding the whole image (so a truncated file fails).
pub fn png_size(path: &Path) -> (u32, u32) {
    let (width, height, _) = png_rgb(path);
    (width, height)
}

/// Width, height and the RGB bytes of a PNG written by the plots (8-bit RGB).
pub fn png_rgb(path: &Path) -> (u32, u32, Vec<u8>) {
    let file =
        std::fs::File::open(path).unwrap_or_else(|error| panic!("{}: {error}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut pixels = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut pixels).unwrap();
    assert_eq!(frame.color_type, png::ColorType::Rgb);
    pixels.truncate(frame.buffer_size());
    (frame.width, frame.height, pixels)
}

/// The trimmed contents of the `<text>` elements of an SVG written by plotters.
pub fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|element| {
            let (_, rest) = element.split_once('>')?;
            let (content, _) = rest.split_once("</text>")?;
            Some(content.trim().to_string())
        })
        .collect()
}
