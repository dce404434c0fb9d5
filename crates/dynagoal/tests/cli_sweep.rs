//! `sweep` as a user runs it: every cell once; re-running resumes, restarts or extends.

mod common;

use common::{dynagoal, metrics_without_wall_clock, stderr, temp_dir};

#[test]
fn sweep_runs_every_cell_once_and_resumes_restarts_or_extends_the_rest() {
    let out = temp_dir("sweep");
    let out_text = out.to_str().unwrap();
    let args = [
        "sweep",
        "--envs",
        "PointReach-v0",
        "--goals",
        "env,ddf",
        "--seeds",
        "0-1",
        "--epochs",
        "1",
        "--out",
        out_text,
        "--jobs",
        "2",
        "--env-kwargs",
        r#"{"max_episode_steps": 10}"#,
    ];
    let first = dynagoal(&args, None);
    assert!(first.status.success(), "{}", stderr(&first));
    let stdout = String::from_utf8_lossy(&first.stdout).into_owned();
    assert_eq!(stdout.matches("done ").count(), 4, "{stdout}");
    for cell in [
        "PointReach-v0__env__seed0",
        "PointReach-v0__env__seed1",
        "PointReach-v0__ddf__seed0",
        "PointReach-v0__ddf__seed1",
    ] {
        assert!(
            out.join(cell).join("summary.json").is_file(),
            "{cell} did not finish"
        );
        // Every cell's env was built with the sweep's env kwargs.
        let config: toml::Table =
            toml::from_str(&std::fs::read_to_string(out.join(cell).join("config.toml")).unwrap())
                .unwrap();
        assert_eq!(
            config["derived"]["max_episode_steps"].as_integer(),
            Some(10),
            "{cell}"
        );
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["cells"].as_array().unwrap().len(), 4);

    // One cell interrupted after a checkpoint resumes; one stopped before its first checkpoint
    // starts over; the others are skipped.
    let reference = metrics_without_wall_clock(&out.join("PointReach-v0__ddf__seed1"));
    std::fs::remove_file(out.join("PointReach-v0__ddf__seed1").join("summary.json")).unwrap();
    let restarted = out.join("PointReach-v0__env__seed0");
    std::fs::remove_file(restarted.join("summary.json")).unwrap();
    std::fs::remove_file(restarted.join("checkpoint.safetensors")).unwrap();
    let second = dynagoal(&args, None);
    assert!(second.status.success(), "{}", stderr(&second));
    let stdout = String::from_utf8_lossy(&second.stdout).into_owned();
    assert_eq!(stdout.matches("skip ").count(), 2, "{stdout}");
    assert!(
        stdout.contains("resume   PointReach-v0__ddf__seed1"),
        "{stdout}"
    );
    assert!(
        stdout.contains("restart  PointReach-v0__env__seed0"),
        "{stdout}"
    );
    for cell in ["PointReach-v0__ddf__seed1", "PointReach-v0__env__seed0"] {
        assert!(out.join(cell).join("summary.json").is_file(), "{cell}");
    }
    assert_eq!(
        metrics_without_wall_clock(&out.join("PointReach-v0__ddf__seed1")),
        reference
    );

    // More epochs extend every finished cell.
    let mut longer = args;
    longer[8] = "2";
    let third = dynagoal(&longer, None);
    assert!(third.status.success(), "{}", stderr(&third));
    let stdout = String::from_utf8_lossy(&third.stdout).into_owned();
    assert_eq!(stdout.matches("extend ").count(), 4, "{stdout}");
    assert_eq!(
        metrics_without_wall_clock(&out.join("PointReach-v0__ddf__seed1")).len(),
        2
    );

    // One more seed swept into the same directory: the manifest lists every cell it holds.
    let mut one_more = longer;
    (one_more[4], one_more[6]) = ("env", "2");
    let fourth = dynagoal(&one_more, None);
    assert!(fourth.status.success(), "{}", stderr(&fourth));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["cells"].as_array().unwrap().len(), 5, "{manifest}");
    assert_eq!(
        manifest["seeds"],
        serde_json::json!([0, 1, 2]),
        "{manifest}"
    );
    assert_eq!(
        manifest["goals"],
        serde_json::json!(["env", "ddf"]),
        "{manifest}"
    );

    // Other settings would leave resumed cells on the old ones: refused.
    let mut other = longer.to_vec();
    other.extend(["--set", "agent.batch_size=64"]);
    let refused = dynagoal(&other, None);
    assert!(
        !refused.status.success() && stderr(&refused).contains("other settings"),
        "{}",
        stderr(&refused)
    );
    std::fs::remove_dir_all(&out).unwrap();
}
