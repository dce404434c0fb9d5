//! `dynagoal plot` and `dynagoal report` as a user runs them, on synthetic run directories with
//! known numbers (`plot_report/fixture.rs`: 2 envs x 2 goal methods x 2 seeds).

#[path = "plot_report/fixture.rs"]
mod fixture;

use std::ffi::OsStr;
use std::path::Path;
use std::process::Output;

fn dynagoal<I: AsRef<OsStr>>(args: impl IntoIterator<Item = I>) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args(args)
        .output()
        .unwrap()
}

fn success(output: Output) -> String {
    assert!(
        output.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).unwrap()
}

/// The failure's message; it must name `file`.
fn failure_naming(output: Output, file: &Path) -> String {
    assert!(!output.status.success(), "expected a failure");
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert!(
        stderr.contains(&file.display().to_string()),
        "{stderr:?} does not name {}",
        file.display()
    );
    stderr
}

#[test]
fn plot_curves_writes_a_png_and_an_svg_with_one_panel_per_env() {
    let root = fixture::temp_dir("cli-curves");
    fixture::write_runs(&root);
    let stdout = success(dynagoal([
        OsStr::new("plot"),
        OsStr::new("curves"),
        root.as_os_str(),
    ]));
    assert!(
        stdout.contains("curves.png") && stdout.contains("curves.svg"),
        "{stdout}"
    );

    // Two envs side by side: one row of panels, 1200 x 450.
    assert_eq!(fixture::png_size(&root.join("curves.png")), (1200, 450));
    let texts = fixture::svg_texts(&std::fs::read_to_string(root.join("curves.svg")).unwrap());
    for text in [
        "FetchPush-v4",
        "FetchReach-v4",
        "env steps",
        "test success",
        "env (2 seeds)",
    ] {
        assert!(
            texts.iter().any(|candidate| candidate == text),
            "no text {text:?} in {texts:?}"
        );
    }
    assert!(
        texts
            .iter()
            .any(|text| text == "ddf (2 seeds, first 4 epochs)"),
        "{texts:?}"
    );
    assert!(
        !texts.iter().any(|text| text.contains("Hidden-v0")),
        "4 levels down is not searched"
    );

    // Two run directories of one env, figures elsewhere: one panel.
    let out = root.join("figures");
    let runs = [
        root.join("FetchPush-v4__env__seed0"),
        root.join("FetchPush-v4__env__seed1"),
    ];
    success(dynagoal([
        OsStr::new("plot"),
        OsStr::new("curves"),
        runs[0].as_os_str(),
        runs[1].as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]));
    assert_eq!(fixture::png_size(&out.join("curves.png")), (1200, 450));
    let texts = fixture::svg_texts(&std::fs::read_to_string(out.join("curves.svg")).unwrap());
    assert!(
        texts.iter().any(|text| text == "FetchPush-v4")
            && !texts.iter().any(|text| text == "FetchReach-v4")
    );
}

#[test]
fn plot_goals_draws_two_views_for_3d_goals_and_one_for_2d() {
    let root = fixture::temp_dir("cli-goals");
    let (three_d, two_d) = (root.join("three"), root.join("two"));
    fixture::write_run(&three_d, &fixture::RUNS[6]);
    fixture::write_goals_csv(&three_d, true);
    fixture::write_goals_csv(&two_d, false);
    success(dynagoal([
        OsStr::new("plot"),
        OsStr::new("goals"),
        three_d.as_os_str(),
    ]));
    assert_eq!(fixture::png_size(&three_d.join("goals.png")), (1300, 600));
    success(dynagoal([
        OsStr::new("plot"),
        OsStr::new("goals"),
        two_d.as_os_str(),
    ]));
    assert_eq!(fixture::png_size(&two_d.join("goals.png")), (760, 600));

    // A maze run gets its walls under the goals: UMaze's 18 wall cells fill a large share of
    // the view; the run without a maze has none of their colour.
    let maze = root.join("maze");
    fixture::write_goals_csv(&maze, false);
    std::fs::write(
        maze.join("config.toml"),
        "env_id = \"AntMaze_UMaze-v5\"\ngoals = \"ddf\"\nseed = 0\n",
    )
    .unwrap();
    success(dynagoal([
        OsStr::new("plot"),
        OsStr::new("goals"),
        maze.as_os_str(),
    ]));
    let wall_pixels = |path: &Path| {
        let (_, _, rgb) = fixture::png_rgb(path);
        // The wall fill, (179, 128, 77) at 55% over white.
        rgb.chunks(3)
            .filter(|pixel| {
                pixel[0].abs_diff(213) <= 2
                    && pixel[1].abs_diff(185) <= 2
                    && pixel[2].abs_diff(157) <= 2
            })
            .count()
    };
    let (width, height) = fixture::png_size(&maze.join("goals.png"));
    let maze_share = wall_pixels(&maze.join("goals.png")) as f64 / f64::from(width * height);
    assert!(maze_share > 0.15, "walls cover {maze_share} of the figure");
    assert_eq!(wall_pixels(&two_d.join("goals.png")), 0);
}

#[test]
fn report_rows_equal_the_hand_computed_numbers() {
    let root = fixture::temp_dir("cli-report");
    fixture::write_runs(&root);
    let report = success(dynagoal([OsStr::new("report"), root.as_os_str()]));
    let (push, reach) = (
        report.find("## FetchPush-v4\n").unwrap(),
        report.find("## FetchReach-v4\n").unwrap(),
    );
    assert!(push < reach && !report.contains("Hidden-v0"), "{report}");
    let (push_section, reach_section) = (&report[push..reach], &report[reach..]);
    for (section, rows) in [
        (push_section, fixture::REPORT_PUSH_ROWS),
        (reach_section, fixture::REPORT_REACH_ROWS),
    ] {
        let lines: Vec<&str> = section.lines().collect();
        assert!(lines.contains(&fixture::REPORT_HEADER), "{section}");
        for row in rows {
            assert!(lines.contains(&row), "missing {row:?} in\n{section}");
        }
        assert!(
            section.contains("*Final test success*: mean over seeds"),
            "definitions under each table"
        );
    }

    let strict = success(dynagoal([
        OsStr::new("report"),
        root.join("reach").as_os_str(),
        "--threshold-low".as_ref(),
        "0.95".as_ref(),
        "--threshold-high".as_ref(),
        "1".as_ref(),
    ]));
    assert!(
        strict.contains("| env steps to 95% | env steps to 100% |"),
        "{strict}"
    );
    assert!(
        strict.contains(
            "| env | 2 | 5 | 0.950 [0.900, 1.000] | 0.950 [0.900, 1.000] | 0.620 [0.560, 0.680] | 5,000 (1/2 seeds) | 5,000 (1/2 seeds) | 5.5 min |"
        ),
        "{strict}"
    );
}

#[test]
fn bad_input_is_an_error_naming_the_file() {
    let root = fixture::temp_dir("cli-errors");
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let message = failure_naming(
        dynagoal([OsStr::new("plot"), OsStr::new("curves"), empty.as_os_str()]),
        &empty,
    );
    assert!(message.contains("no run directories"), "{message}");
    let message = failure_naming(dynagoal([OsStr::new("report"), empty.as_os_str()]), &empty);
    assert!(message.contains("no run directories"), "{message}");

    let message = failure_naming(
        dynagoal([OsStr::new("plot"), OsStr::new("goals"), empty.as_os_str()]),
        &empty.join("goals.csv"),
    );
    assert!(message.contains("snapshots.every"), "{message}");

    let run = root.join("run");
    fixture::write_run(&run, &fixture::RUNS[0]);
    std::fs::write(
        run.join("metrics.csv"),
        "epoch,env_steps,test_success\n0,1000,0.5\n1,2000\n",
    )
    .unwrap();
    let message = failure_naming(
        dynagoal([OsStr::new("report"), run.as_os_str()]),
        &run.join("metrics.csv"),
    );
    assert!(message.contains("line 3"), "{message}");
    let message = failure_naming(
        dynagoal([OsStr::new("plot"), OsStr::new("curves"), run.as_os_str()]),
        &run.join("metrics.csv"),
    );
    assert!(message.contains("line 3"), "{message}");

    std::fs::write(
        run.join("metrics.csv"),
        "epoch,env_steps,wall_time_s\n0,1000,1.5\n",
    )
    .unwrap();
    let message = failure_naming(
        dynagoal([OsStr::new("report"), run.as_os_str()]),
        &run.join("metrics.csv"),
    );
    assert!(message.contains("no column \"test_success\""), "{message}");

    std::fs::write(run.join("config.toml"), "env_id = 3\n").unwrap();
    failure_naming(
        dynagoal([OsStr::new("report"), run.as_os_str()]),
        &run.join("config.toml"),
    );

    std::fs::write(
        run.join("goals.csv"),
        "epoch,env_steps,kind,x,y,z\n0,1,proposed_goal,1,oops,2\n",
    )
    .unwrap();
    let message = failure_naming(
        dynagoal([OsStr::new("plot"), OsStr::new("goals"), run.as_os_str()]),
        &run.join("goals.csv"),
    );
    assert!(message.contains("line 2, column y"), "{message}");
}
