//! Config files and `--set` overrides, turned into a `TrainConfig` before it is validated.
//!
//! Order: the task's preset (`configs/<task>.toml`, compiled in) or `--config FILE`, then each
//! `--set dotted.key=value` in order. Unknown keys are rejected by serde's
//! `deny_unknown_fields`, whose message names the key and the valid ones.

use crate::RunError;
use dynagoal_core::EnvKwargs;
use dynagoal_learn::config::Algorithm;
use dynagoal_learn::config::TrainConfig;
use dynagoal_learn::nn::KernelChoice;
use std::path::Path;

/// Per-task presets, one file per task in `configs/`.
const PRESETS: &[(&str, &str)] = &[
    (
        "fetch_reach",
        include_str!("../../../configs/fetch_reach.toml"),
    ),
    (
        "fetch_push",
        include_str!("../../../configs/fetch_push.toml"),
    ),
    (
        "fetch_pick_and_place",
        include_str!("../../../configs/fetch_pick_and_place.toml"),
    ),
    (
        "fetch_slide",
        include_str!("../../../configs/fetch_slide.toml"),
    ),
    (
        "point_reach",
        include_str!("../../../configs/point_reach.toml"),
    ),
    (
        "antmaze_umaze",
        include_str!("../../../configs/antmaze_umaze.toml"),
    ),
    (
        "antmaze_medium",
        include_str!("../../../configs/antmaze_medium.toml"),
    ),
    (
        "antmaze_large",
        include_str!("../../../configs/antmaze_large.toml"),
    ),
    (
        "antmaze_umaze_v4",
        include_str!("../../../configs/antmaze_umaze_v4.toml"),
    ),
    (
        "antmaze_medium_v4",
        include_str!("../../../configs/antmaze_medium_v4.toml"),
    ),
    (
        "antmaze_large_v4",
        include_str!("../../../configs/antmaze_large_v4.toml"),
    ),
    (
        "pointmaze_umaze",
        include_str!("../../../configs/pointmaze_umaze.toml"),
    ),
    (
        "pointmaze_medium",
        include_str!("../../../configs/pointmaze_medium.toml"),
    ),
    (
        "pointmaze_large",
        include_str!("../../../configs/pointmaze_large.toml"),
    ),
    // Fixed-start maps (an [env] maze_map), selected with --preset NAME or --config FILE.
    (
        "antmaze_umaze_fixed",
        include_str!("../../../configs/antmaze_umaze_fixed.toml"),
    ),
    (
        "antmaze_umaze_corner",
        include_str!("../../../configs/antmaze_umaze_corner.toml"),
    ),
    (
        "pointmaze_umaze_fixed",
        include_str!("../../../configs/pointmaze_umaze_fixed.toml"),
    ),
    (
        "pointmaze_medium_fixed",
        include_str!("../../../configs/pointmaze_medium_fixed.toml"),
    ),
    (
        "pointmaze_umaze_corner",
        include_str!("../../../configs/pointmaze_umaze_corner.toml"),
    ),
    (
        "pointmaze_medium_corner",
        include_str!("../../../configs/pointmaze_medium_corner.toml"),
    ),
];

/// Overlays that `--preset NAME` applies on top of the task config, in `configs/presets/`.
const OVERLAYS: &[(&str, &str)] = &[
    (
        "her_1_worker",
        include_str!("../../../configs/presets/her_1_worker.toml"),
    ),
    (
        "her_8_workers",
        include_str!("../../../configs/presets/her_8_workers.toml"),
    ),
    (
        "her_19_workers",
        include_str!("../../../configs/presets/her_19_workers.toml"),
    ),
    (
        "paper_ddf",
        include_str!("../../../configs/presets/paper_ddf.toml"),
    ),
    (
        "ddf_balanced",
        include_str!("../../../configs/presets/ddf_balanced.toml"),
    ),
    (
        "ddf_competence",
        include_str!("../../../configs/presets/ddf_competence.toml"),
    ),
    (
        "ddf_frontier",
        include_str!("../../../configs/presets/ddf_frontier.toml"),
    ),
    (
        "rl_zoo_sac",
        include_str!("../../../configs/presets/rl_zoo_sac.toml"),
    ),
    (
        "rl_zoo_tqc",
        include_str!("../../../configs/presets/rl_zoo_tqc.toml"),
    ),
    (
        "sac_8_workers",
        include_str!("../../../configs/presets/sac_8_workers.toml"),
    ),
    (
        "tqc_8_workers",
        include_str!("../../../configs/presets/tqc_8_workers.toml"),
    ),
    (
        "pointmaze_her_ddpg",
        include_str!("../../../configs/presets/pointmaze_her_ddpg.toml"),
    ),
    (
        "antmaze_her_ddpg",
        include_str!("../../../configs/presets/antmaze_her_ddpg.toml"),
    ),
];

/// The overlay `--algo NAME` applies first (rl-zoo's recipe for that backbone), or, for DDPG
/// (the defaults are baselines' recipe), only the `agent.algo` setting.
pub fn algo_layers(algo: Algorithm) -> (Vec<String>, Vec<String>) {
    match algo {
        Algorithm::Ddpg => (Vec::new(), vec!["agent.algo=\"ddpg\"".to_string()]),
        Algorithm::Sac | Algorithm::Tqc => (vec![format!("rl_zoo_{}", algo.name())], Vec::new()),
    }
}

/// `FetchPickAndPlaceDense-v4` -> `fetch_pick_and_place`.
pub fn preset_name(env_id: &str) -> String {
    let (stem, version) = env_id.split_once('-').unwrap_or((env_id, ""));
    let stem = stem.strip_suffix("Dense").unwrap_or(stem);
    // One preset per robot and maze size, whatever the goal and reset cells:
    // `AntMaze_Medium_Diverse_GR` -> `antmaze_medium`, `PointMaze_Large` -> `pointmaze_large`.
    // Open has UMaze's episode length and shares its preset. AntMaze-v4's Ant takes none of the
    // Ant-v5 options the v5 recipe sets, so the v4 ids have presets of their own.
    for (prefix, robot) in [("AntMaze_", "antmaze"), ("PointMaze_", "pointmaze")] {
        if let Some(map) = stem.strip_prefix(prefix) {
            let map = map.split('_').next().unwrap_or(map).to_lowercase();
            let map = match map.as_str() {
                "open" => "umaze",
                map => map,
            };
            return match (robot, version) {
                ("antmaze", "v4") => format!("{robot}_{map}_v4"),
                _ => format!("{robot}_{map}"),
            };
        }
    }
    let mut name = String::new();
    for (i, c) in stem.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                name.push('_');
            }
            name.push(c.to_ascii_lowercase());
        } else {
            name.push(c);
        }
    }
    name
}

fn preset_text(env_id: &str) -> Option<&'static str> {
    let name = preset_name(env_id);
    PRESETS
        .iter()
        .find(|(preset, _)| *preset == name)
        .map(|(_, text)| *text)
}

/// Deep-merges `overlay` into `base`: tables merge key by key, other values replace.
fn merge(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(base_table)), toml::Value::Table(overlay_table)) => {
                merge(base_table, overlay_table)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// Parses `--env-kwargs JSON` (Gymnasium's keyword arguments, e.g. `{"maze_map": [[1, 1, 1],
/// [1, "r", 1], [1, "g", 1], [1, 1, 1]]}`); an unknown key or a bad cell is named.
/// `--env-kwargs` when given, else no kwargs.
pub fn env_kwargs_arg(json: Option<&str>) -> Result<EnvKwargs, RunError> {
    Ok(json.map(parse_env_kwargs).transpose()?.unwrap_or_default())
}

pub fn parse_env_kwargs(json: &str) -> Result<EnvKwargs, RunError> {
    serde_json::from_str(json).map_err(|source| RunError::EnvKwargs {
        json: json.to_string(),
        source,
    })
}

/// Reads the config for `env_id` (the task preset or `file`), applies the `presets` overlays, the
/// `--set` overrides and the `--env-kwargs` in that order, and deserialises it (not yet
/// validated). A preset name is an overlay of `configs/presets/` or a task config of `configs/`
/// (e.g. `antmaze_umaze_fixed`).
pub fn load_with_presets(
    env_id: &str,
    file: Option<&Path>,
    presets: &[String],
    overrides: &[String],
    env_kwargs: Option<&EnvKwargs>,
) -> Result<TrainConfig, RunError> {
    let mut all_overrides = Vec::new();
    for name in presets {
        let Some((_, text)) = OVERLAYS
            .iter()
            .chain(PRESETS)
            .find(|(preset, _)| preset == name)
        else {
            let names: Vec<&str> = OVERLAYS
                .iter()
                .chain(PRESETS)
                .map(|(preset, _)| *preset)
                .collect();
            return Err(RunError::UnknownPreset {
                name: name.clone(),
                known: names.join(", "),
            });
        };
        all_overrides.push(Layer::Table(
            toml::from_str(text).expect("bundled presets are valid TOML"),
        ));
    }
    all_overrides.extend(
        overrides
            .iter()
            .map(|assignment| Layer::Assignment(assignment.clone())),
    );
    let mut config = load_layers(env_id, file, all_overrides)?;
    if let Some(kwargs) = env_kwargs {
        config.env = config.env.overlaid_with(kwargs);
    }
    Ok(config)
}

enum Layer {
    Table(toml::Table),
    Assignment(String),
}

fn load_layers(
    env_id: &str,
    file: Option<&Path>,
    layers: Vec<Layer>,
) -> Result<TrainConfig, RunError> {
    let (text, origin) = match file {
        Some(path) => (
            std::fs::read_to_string(path).map_err(|source| RunError::ReadConfig {
                path: path.display().to_string(),
                source,
            })?,
            path.display().to_string(),
        ),
        None => match preset_text(env_id) {
            Some(text) => (
                text.to_string(),
                format!("configs/{}.toml", preset_name(env_id)),
            ),
            None => (String::new(), "the built-in defaults".to_string()),
        },
    };
    let mut table: toml::Table = match toml::from_str(&text) {
        Ok(table) => table,
        Err(source) => return Err(RunError::ConfigToml { origin, source }),
    };
    for layer in layers {
        match layer {
            Layer::Table(overlay) => merge(&mut table, overlay),
            Layer::Assignment(assignment) => apply_override(&mut table, &assignment)?,
        }
    }
    let mut config: TrainConfig = match toml::Value::Table(table).try_into() {
        Ok(config) => config,
        Err(source) => return Err(RunError::ConfigValues { origin, source }),
    };
    if let Some(kernel) = kernel_from_environment()? {
        config.nn.kernel = kernel;
    }
    Ok(config)
}

/// The environment variable that forces `nn.kernel` (over config files and `--set`).
pub const KERNEL_VARIABLE: &str = "DYNAGOAL_NN_KERNEL";

/// `nn.kernel` from [`KERNEL_VARIABLE`], when it is set.
pub fn kernel_from_environment() -> Result<Option<KernelChoice>, RunError> {
    let Ok(value) = std::env::var(KERNEL_VARIABLE) else {
        return Ok(None);
    };
    toml::Value::String(value.clone())
        .try_into()
        .map(Some)
        .map_err(|_| RunError::KernelVariable {
            variable: KERNEL_VARIABLE,
            value,
        })
}

/// Applies `a.b.c=value` to a TOML table. The value is parsed as TOML (numbers, booleans,
/// arrays, inline tables) and taken as a string when it does not parse.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), RunError> {
    let problem = |problem: String| RunError::Override {
        assignment: assignment.to_string(),
        problem,
    };
    let Some((key, raw)) = assignment.split_once('=') else {
        return Err(problem(
            "expected key=value, e.g. --set agent.batch_size=512".into(),
        ));
    };
    let path: Vec<&str> = key.trim().split('.').collect();
    if path.iter().any(|part| part.is_empty()) {
        return Err(problem("empty key segment".into()));
    }
    let value = toml::from_str::<toml::Table>(&format!("value = {raw}"))
        .ok()
        .and_then(|mut parsed| parsed.remove("value"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
    let (last, parents) = path.split_last().expect("non-empty path");
    let mut current = table;
    for (depth, part) in parents.iter().enumerate() {
        let entry = current
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = match entry {
            toml::Value::Table(inner) => inner,
            _ => {
                return Err(problem(format!(
                    "{} is a value, not a section",
                    path[..=depth].join(".")
                )));
            }
        };
    }
    current.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(
        env_id: &str,
        file: Option<&Path>,
        overrides: &[String],
    ) -> Result<TrainConfig, RunError> {
        load_with_presets(env_id, file, &[], overrides, None)
    }

    /// `--algo tqc` / `--algo sac` give rl-zoo's Fetch recipe on any task config, with one
    /// update per env step (100 per cycle of 2 episodes of 50 steps); --set still wins.
    #[test]
    fn algo_recipes_set_rl_zoo_values_and_one_update_per_env_step() {
        use dynagoal_learn::config::Discount;
        for algo in [Algorithm::Sac, Algorithm::Tqc] {
            for env_id in ["FetchReach-v4", "FetchPush-v4"] {
                let (presets, overrides) = algo_layers(algo);
                let config = load_with_presets(env_id, None, &presets, &overrides, None).unwrap();
                let agent = &config.agent;
                assert_eq!(agent.algo, algo);
                assert_eq!(
                    (agent.batch_size, agent.discount, agent.clip_target),
                    (2048, Discount::Fixed(0.95), false)
                );
                let steps_per_cycle = config.schedule.episodes_per_cycle * 50;
                assert_eq!(agent.updates_per_cycle, steps_per_cycle, "{env_id}");
                assert_eq!(config.sac.hidden, [512, 512, 512]);
                assert_eq!((config.sac.tau, config.sac.critics), (0.05, 2));
            }
        }
        let (presets, overrides) = algo_layers(Algorithm::Ddpg);
        let ddpg = load_with_presets("FetchPush-v4", None, &presets, &overrides, None).unwrap();
        assert_eq!(
            ddpg,
            load_with_presets("FetchPush-v4", None, &[], &[], None).unwrap(),
            "--algo ddpg is the default config"
        );
        let overridden = load_with_presets(
            "FetchReach-v4",
            None,
            &algo_layers(Algorithm::Tqc).0,
            &["agent.batch_size=64".into()],
            None,
        )
        .unwrap();
        assert_eq!(overridden.agent.batch_size, 64);
    }

    #[test]
    fn presets_overlay_the_task_config_and_set_wins() {
        let config = load_with_presets(
            "FetchPush-v4",
            None,
            &["her_19_workers".into()],
            &["agent.batch_size=1000".into()],
            None,
        )
        .unwrap();
        assert_eq!(config.schedule.episodes_per_cycle, 38);
        assert_eq!(
            config.schedule.epochs, 20,
            "the task config is kept under the overlay"
        );
        assert_eq!(config.agent.batch_size, 1000);

        // The object tasks default to the 8-worker recipe; her_1_worker gives back the
        // baselines 1-worker recipe and changes nothing else.
        let default = load_with_presets("FetchPush-v4", None, &[], &[], None).unwrap();
        assert_eq!(
            (
                default.schedule.episodes_per_cycle,
                default.agent.batch_size
            ),
            (16, 2048)
        );
        let one_worker =
            load_with_presets("FetchPush-v4", None, &["her_1_worker".into()], &[], None).unwrap();
        assert_eq!(
            (
                one_worker.schedule.episodes_per_cycle,
                one_worker.agent.batch_size
            ),
            (2, 256)
        );
        let mut expected = default.clone();
        expected.schedule.episodes_per_cycle = 2;
        expected.agent.batch_size = 256;
        assert_eq!(one_worker, expected);
        for (name, _) in OVERLAYS {
            load_with_presets("FetchReach-v4", None, &[name.to_string()], &[], None).unwrap();
        }
        let error = load_with_presets("FetchPush-v4", None, &["her_20_workers".into()], &[], None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("her_19_workers"), "{error}");
    }

    #[test]
    fn fixed_start_presets_carry_their_maze_map_and_env_kwargs_win() {
        use dynagoal_core::env_kwargs::MazeCell;
        for (env_id, preset, start) in [
            ("AntMaze_UMaze-v5", "antmaze_umaze_fixed", (1, 1)),
            ("AntMaze_UMaze-v5", "antmaze_umaze_corner", (1, 1)),
            ("PointMaze_UMaze-v3", "pointmaze_umaze_fixed", (1, 1)),
            ("PointMaze_Medium-v3", "pointmaze_medium_fixed", (1, 1)),
            ("PointMaze_UMaze-v3", "pointmaze_umaze_corner", (1, 1)),
            ("PointMaze_Medium-v3", "pointmaze_medium_corner", (1, 1)),
        ] {
            let config = load_with_presets(env_id, None, &[preset.into()], &[], None).unwrap();
            let map = config.env.maze_map.clone().expect("a maze_map");
            assert_eq!(map[start.0][start.1], MazeCell::Reset, "{preset}");
            // The task preset's settings are kept (the file is complete on its own).
            assert_eq!(
                config,
                load(
                    env_id,
                    Some(&configs_dir().join(format!("{preset}.toml"))),
                    &[]
                )
                .unwrap()
            );
            dynagoal_envs::maze_task(env_id, &config.env)
                .unwrap_or_else(|e| panic!("{preset}: {e}"));
        }
        let steps = EnvKwargs {
            max_episode_steps: Some(7),
            ..EnvKwargs::default()
        };
        let config = load_with_presets(
            "PointMaze_UMaze-v3",
            None,
            &["pointmaze_umaze_fixed".into()],
            &[],
            Some(&steps),
        )
        .unwrap();
        assert_eq!(config.env.max_episode_steps, Some(7));
        assert!(config.env.maze_map.is_some(), "the preset's map stays");
        let error =
            crate::error_message(&parse_env_kwargs(r#"{"maze_map": [[1, "x"]]}"#).unwrap_err());
        assert!(error.contains("\"x\" is not a cell"), "{error}");
        let error = crate::error_message(&parse_env_kwargs(r#"{"max_steps": 3}"#).unwrap_err());
        assert!(
            error.contains("max_steps") && error.contains("max_episode_steps"),
            "{error}"
        );
    }

    #[test]
    fn antmaze_v5_trains_with_the_sac_recipe_and_antmaze_her_ddpg_restores_the_v4_one() {
        let sac = load("AntMaze_UMaze-v5", None, &[]).unwrap();
        assert_eq!(sac.agent.algo, Algorithm::Sac);
        assert_eq!(sac.env.frame_skip, Some(10));
        let task = dynagoal_envs::maze_task("AntMaze_UMaze-v5", &sac.env).unwrap();
        assert!(task.terminate_when_flipped);
        // The fixed-start presets train with the same recipe.
        for preset in ["antmaze_umaze_fixed", "antmaze_umaze_corner"] {
            let fixed =
                load_with_presets("AntMaze_UMaze-v5", None, &[preset.into()], &[], None).unwrap();
            assert_eq!(
                (&fixed.agent, &fixed.sac, fixed.env.frame_skip),
                (&sac.agent, &sac.sac, sac.env.frame_skip),
                "{preset}"
            );
            assert!(fixed.coverage.enabled, "{preset} measures coverage");
        }
        // The overlay gives back the DDPG recipe the v4 ids keep, on the registered Ant-v5.
        let ddpg = load_with_presets(
            "AntMaze_UMaze-v5",
            None,
            &["antmaze_her_ddpg".into()],
            &[],
            None,
        )
        .unwrap();
        let v4 = load("AntMaze_UMaze-v4", None, &[]).unwrap();
        assert_eq!(v4.agent.algo, Algorithm::Ddpg);
        assert_eq!(
            (
                &ddpg.agent,
                &ddpg.ddpg,
                &ddpg.sac,
                &ddpg.schedule,
                &ddpg.ddf
            ),
            (&v4.agent, &v4.ddpg, &v4.sac, &v4.schedule, &v4.ddf)
        );
        let registered = dynagoal_envs::maze_task("AntMaze_UMaze-v5", &EnvKwargs::default());
        assert_eq!(
            dynagoal_envs::maze_task("AntMaze_UMaze-v5", &ddpg.env).unwrap(),
            registered.unwrap()
        );
        // AntMaze-v4's Ant takes none of Ant-v5's options: the error names the first one given.
        let error = crate::error_message(
            &dynagoal_envs::maze_task("AntMaze_UMaze-v4", &sac.env).unwrap_err(),
        );
        assert!(
            error.contains("include_cfrc_ext_in_observation does not apply to this env"),
            "{error}"
        );
    }

    #[test]
    fn every_maze_id_builds_its_env_from_its_preset() {
        for id in dynagoal_envs::valid_ids() {
            if id.starts_with("AntMaze_") || id.starts_with("PointMaze_") {
                let config = load(&id, None, &[]).unwrap();
                dynagoal_envs::maze_task(&id, &config.env)
                    .unwrap_or_else(|e| panic!("{id} with configs/{}.toml: {e}", preset_name(&id)));
            }
        }
    }

    fn configs_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    #[test]
    fn preset_names_follow_the_env_id() {
        assert_eq!(
            preset_name("FetchPickAndPlaceDense-v4"),
            "fetch_pick_and_place"
        );
        assert_eq!(preset_name("FetchReach-v4"), "fetch_reach");
        assert_eq!(preset_name("PointReach-v0"), "point_reach");
        assert_eq!(preset_name("AntMaze_UMazeDense-v5"), "antmaze_umaze");
        assert_eq!(preset_name("AntMaze_Open_Diverse_G-v4"), "antmaze_umaze_v4");
        assert_eq!(preset_name("AntMaze_Medium-v4"), "antmaze_medium_v4");
        assert_eq!(
            preset_name("AntMaze_Medium_Diverse_GRDense-v5"),
            "antmaze_medium"
        );
        assert_eq!(preset_name("AntMaze_Large-v5"), "antmaze_large");
        assert_eq!(
            preset_name("PointMaze_Open_Diverse_GR-v3"),
            "pointmaze_umaze"
        );
        assert_eq!(preset_name("PointMaze_MediumDense-v3"), "pointmaze_medium");
        assert_eq!(
            preset_name("PointMaze_Large_Diverse_G-v3"),
            "pointmaze_large"
        );
    }

    #[test]
    fn every_env_id_has_a_bundled_preset() {
        for id in dynagoal_envs::valid_ids() {
            assert!(
                preset_text(&id).is_some(),
                "{id} would train with the built-in defaults (no configs/{}.toml)",
                preset_name(&id)
            );
        }
    }

    #[test]
    fn every_config_file_is_bundled() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let stems = |dir: &Path| -> Vec<String> {
            let mut stems: Vec<String> = std::fs::read_dir(dir)
                .unwrap()
                .filter_map(|entry| {
                    let path = entry.unwrap().path();
                    (path.extension()? == "toml")
                        .then(|| path.file_stem().unwrap().to_string_lossy().into_owned())
                })
                .collect();
            stems.sort();
            stems
        };
        let names = |list: &[(&str, &str)]| {
            let mut names: Vec<String> = list.iter().map(|(name, _)| name.to_string()).collect();
            names.sort();
            names
        };
        assert_eq!(stems(&root), names(PRESETS), "configs/*.toml vs PRESETS");
        assert_eq!(
            stems(&root.join("presets")),
            names(OVERLAYS),
            "configs/presets/*.toml vs OVERLAYS"
        );
    }

    #[test]
    fn every_preset_parses() {
        for (name, text) in PRESETS.iter().chain(OVERLAYS) {
            let table: toml::Table = toml::from_str(text).unwrap();
            let _: TrainConfig = toml::Value::Table(table)
                .try_into()
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    #[test]
    fn overrides_set_nested_values_and_unknown_keys_are_named() {
        let config = load(
            "FetchPush-v4",
            None,
            &["agent.batch_size=512".into(), "ddpg.hidden=[64, 64]".into()],
        )
        .unwrap();
        assert_eq!(config.agent.batch_size, 512);
        assert_eq!(config.ddpg.hidden, vec![64, 64]);
        let error = crate::error_message(
            &load("FetchPush-v4", None, &["agent.batch_sise=512".into()]).unwrap_err(),
        );
        assert!(
            error.contains("batch_sise") && error.contains("batch_size"),
            "{error}"
        );
        let error = crate::error_message(
            &load("FetchPush-v4", None, &["agent.batch_size=many".into()]).unwrap_err(),
        );
        assert!(error.contains("batch_size"), "{error}");
        assert!(load("FetchPush-v4", None, &["agent".into()]).is_err());
    }
}
