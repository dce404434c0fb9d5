//! MuJoCo's offscreen renderer through the envs crate's API: frames follow the state, the goal
//! marker is drawn where the goal projects, and rendering changes nothing in the simulation.
//! Needs libEGL and Mesa (scripts/setup_render.sh installs them).

use dynagoal_core::{EnvKwargs, GoalEnv, GoalObservation, ResetOptions};
use dynagoal_envs::render::{Frame, Renderable, Renderer};
use dynagoal_envs::{AssetDir, make_fetch, make_maze};

const WIDTH: u32 = 160;

const HEIGHT: u32 = 120;

fn renderer(env: &mut dyn Renderable) -> Renderer {
    Renderer::new(env, WIDTH, HEIGHT).unwrap_or_else(|error| panic!("{error}"))
}

fn is_red([red, green, blue]: [u8; 3]) -> bool {
    red > 100 && u16::from(red) > 2 * u16::from(green) && u16::from(red) > 2 * u16::from(blue)
}

/// Whether any pixel within `radius` of the point `at` (column, row) is red.
fn red_near(frame: &Frame, at: (f64, f64), radius: i64) -> bool {
    let (column, row) = (at.0 as i64, at.1 as i64);
    (-radius..=radius).any(|dy| {
        (-radius..=radius).any(|dx| {
            let (x, y) = (column + dx, row + dy);
            (0..i64::from(frame.width)).contains(&x)
                && (0..i64::from(frame.height)).contains(&y)
                && is_red(frame.pixel(x as u32, y as u32))
        })
    })
}

fn differing_pixels(a: &Frame, b: &Frame) -> usize {
    a.rgb
        .chunks(3)
        .zip(b.rgb.chunks(3))
        .filter(|(p, q)| p != q)
        .count()
}

fn frames_follow_the_state_and_have_the_requested_size() {
    let mut env = make_fetch("FetchPush-v4", &AssetDir::locate()).unwrap();
    let mut observation = GoalObservation::for_spec(env.spec());
    env.reset(&ResetOptions::seeded(3), &mut observation)
        .unwrap();
    let mut renderer = renderer(&mut env);
    let first = renderer.render(&mut env, "").unwrap();
    assert_eq!((first.width, first.height), (WIDTH, HEIGHT));
    assert_eq!(first.rgb.len(), (3 * WIDTH * HEIGHT) as usize);
    let again = renderer.render(&mut env, "").unwrap();
    assert_eq!(first, again, "the same state renders the same frame");
    for _ in 0..10 {
        env.step(&[1.0, 0.0, -1.0, 1.0], &mut observation).unwrap();
    }
    let moved = renderer.render(&mut env, "").unwrap();
    assert!(
        differing_pixels(&first, &moved) > 100,
        "the moved arm changes the picture ({} pixels differ)",
        differing_pixels(&first, &moved)
    );
    let captioned = renderer.render(&mut env, "episode 1").unwrap();
    assert!(
        differing_pixels(&moved, &captioned) > 50,
        "the caption is drawn"
    );
}

fn the_fetch_goal_marker_is_drawn_where_the_goal_projects() {
    let mut env = make_fetch("FetchReach-v4", &AssetDir::locate()).unwrap();
    let mut observation = GoalObservation::for_spec(env.spec());
    let (goal_a, goal_b) = ([1.45, 0.6, 0.6], [1.25, 0.55, 0.7]);
    let options = ResetOptions {
        goal: Some(goal_a.to_vec()),
        ..ResetOptions::seeded(0)
    };
    env.reset(&options, &mut observation).unwrap();
    let mut renderer = renderer(&mut env);
    let camera = env.camera();
    let project = |goal| {
        camera
            .project(goal, WIDTH, HEIGHT, renderer.fovy_degrees())
            .unwrap()
    };
    let (at_a, at_b) = (project(goal_a), project(goal_b));
    assert!(
        at_a.0 > 0.0 && at_a.0 < f64::from(WIDTH) && at_b.1 > 0.0 && at_b.1 < f64::from(HEIGHT)
    );
    let frame_a = renderer.render(&mut env, "").unwrap();
    env.set_goal(&goal_b, &mut observation).unwrap();
    let frame_b = renderer.render(&mut env, "").unwrap();
    assert!(red_near(&frame_a, at_a, 1), "marker at goal A in frame A");
    assert!(
        !red_near(&frame_a, at_b, 3),
        "nothing red at goal B in frame A"
    );
    assert!(red_near(&frame_b, at_b, 1), "marker at goal B in frame B");
    assert!(!red_near(&frame_b, at_a, 3), "the marker left goal A");
}

/// A maze's goal marker is red where the goal projects (at `height`, half the scaled wall
/// height) and nothing is red at the `empty` point.
fn assert_maze_marker(id: &str, goal: [f64; 2], start: [f64; 2], empty: [f64; 2], height: f64) {
    let mut env = make_maze(id, &EnvKwargs::default(), &AssetDir::locate()).unwrap();
    let mut observation = GoalObservation::for_spec(env.spec());
    let options = ResetOptions {
        goal: Some(goal.to_vec()),
        initial_xy: Some(start),
        ..ResetOptions::seeded(0)
    };
    env.reset(&options, &mut observation).unwrap();
    let mut renderer = renderer(&mut env);
    let frame = renderer.render(&mut env, "").unwrap();
    let camera = env.camera();
    let fovy = renderer.fovy_degrees();
    let at_goal = camera
        .project([goal[0], goal[1], height], WIDTH, HEIGHT, fovy)
        .unwrap();
    let at_empty = camera
        .project([empty[0], empty[1], height], WIDTH, HEIGHT, fovy)
        .unwrap();
    assert!(red_near(&frame, at_goal, 1), "{id}: marker at the goal");
    assert!(
        !red_near(&frame, at_empty, 3),
        "{id}: nothing red away from the goal"
    );
}

fn the_ant_maze_goal_marker_is_drawn_where_the_goal_projects() {
    assert_maze_marker(
        "AntMaze_UMaze-v5",
        [4.0, 4.0],
        [-4.0, -4.0],
        [-4.0, -4.0],
        1.0,
    );
}

fn the_point_maze_goal_marker_is_drawn_where_the_goal_projects() {
    // The ball is reddish brown, so the empty point is another cell than the start.
    assert_maze_marker(
        "PointMaze_UMaze-v3",
        [1.0, 1.0],
        [-1.0, -1.0],
        [-1.0, 1.0],
        0.2,
    );
}

fn rendering_changes_nothing_in_the_simulation() {
    let assets = AssetDir::locate();
    let mut rendered = make_fetch("FetchPush-v4", &assets).unwrap();
    let mut plain = make_fetch("FetchPush-v4", &assets).unwrap();
    let mut observation_rendered = GoalObservation::for_spec(plain.spec());
    let mut observation_plain = observation_rendered.clone();
    rendered
        .reset(&ResetOptions::seeded(5), &mut observation_rendered)
        .unwrap();
    plain
        .reset(&ResetOptions::seeded(5), &mut observation_plain)
        .unwrap();
    let mut renderer = renderer(&mut rendered);
    for step in 0..20 {
        let action = [0.5, -0.3, if step < 10 { -1.0 } else { 0.4 }, 0.2];
        renderer.render(&mut rendered, "").unwrap();
        rendered.step(&action, &mut observation_rendered).unwrap();
        plain.step(&action, &mut observation_plain).unwrap();
        assert_eq!(observation_rendered, observation_plain, "step {step}");
    }
}

fn a_renderer_refuses_another_model() {
    let assets = AssetDir::locate();
    let mut push = make_fetch("FetchPush-v4", &assets).unwrap();
    let mut reach = make_fetch("FetchReach-v4", &assets).unwrap();
    let mut observation = GoalObservation::for_spec(reach.spec());
    reach
        .reset(&ResetOptions::seeded(0), &mut observation)
        .unwrap();
    let mut renderer = renderer(&mut push);
    let error = renderer.render(&mut reach, "").unwrap_err();
    assert!(error.to_string().contains("another model"), "{error}");
    assert!(
        Renderer::new(&mut push, 8, 8).is_err(),
        "too small a frame is an error"
    );
}

/// Python users make several envs that render in one process (Gymnasium's `check_env` remakes
/// an env per render mode while the first lives): each renderer draws its own model, whichever
/// was made or dropped last on the thread.
fn renderers_sharing_a_thread_each_draw_their_own_scene() {
    let assets = AssetDir::locate();
    let mut push = make_fetch("FetchPush-v4", &assets).unwrap();
    let mut reach = make_fetch("FetchReach-v4", &assets).unwrap();
    let mut observation = GoalObservation::for_spec(push.spec());
    push.reset(&ResetOptions::seeded(1), &mut observation)
        .unwrap();
    let mut reach_observation = GoalObservation::for_spec(reach.spec());
    reach
        .reset(&ResetOptions::seeded(2), &mut reach_observation)
        .unwrap();
    let mut push_renderer = renderer(&mut push);
    let push_alone = push_renderer.render(&mut push, "").unwrap();
    let mut reach_renderer = renderer(&mut reach);
    let reach_alone = reach_renderer.render(&mut reach, "").unwrap();
    assert!(differing_pixels(&push_alone, &reach_alone) > 0);
    for _ in 0..3 {
        assert_eq!(push_renderer.render(&mut push, "").unwrap(), push_alone);
        assert_eq!(reach_renderer.render(&mut reach, "").unwrap(), reach_alone);
    }
    drop(reach_renderer);
    assert_eq!(push_renderer.render(&mut push, "").unwrap(), push_alone);
    let mut again = renderer(&mut reach);
    assert_eq!(again.render(&mut reach, "").unwrap(), reach_alone);
    drop(push_renderer);
    assert_eq!(again.render(&mut reach, "").unwrap(), reach_alone);
    // With every renderer gone, a new one still draws (each used to have its own EGL context,
    // and one made after the last was destroyed crashed Mesa).
    drop(again);
    let mut last = renderer(&mut push);
    assert_eq!(last.render(&mut push, "").unwrap(), push_alone);
}

/// Each check runs in a process of its own (this binary again, `harness = false` in Cargo.toml):
/// a second renderer in one process, after the first was dropped, crashed it with SIGSEGV in the
/// GL stack (Mesa's software rasteriser) on the same thread and now and then on another thread.
/// The binary makes one renderer per process. Arguments that are not options filter the checks
/// by name, as libtest's do.
fn main() {
    const CHILD: &str = "DYNAGOAL_RENDER_CHECK";
    let checks: [(&str, fn()); 7] = [
        (
            "frames_follow_the_state_and_have_the_requested_size",
            frames_follow_the_state_and_have_the_requested_size,
        ),
        (
            "the_fetch_goal_marker_is_drawn_where_the_goal_projects",
            the_fetch_goal_marker_is_drawn_where_the_goal_projects,
        ),
        (
            "the_ant_maze_goal_marker_is_drawn_where_the_goal_projects",
            the_ant_maze_goal_marker_is_drawn_where_the_goal_projects,
        ),
        (
            "the_point_maze_goal_marker_is_drawn_where_the_goal_projects",
            the_point_maze_goal_marker_is_drawn_where_the_goal_projects,
        ),
        (
            "rendering_changes_nothing_in_the_simulation",
            rendering_changes_nothing_in_the_simulation,
        ),
        (
            "a_renderer_refuses_another_model",
            a_renderer_refuses_another_model,
        ),
        (
            "renderers_sharing_a_thread_each_draw_their_own_scene",
            renderers_sharing_a_thread_each_draw_their_own_scene,
        ),
    ];
    if let Ok(name) = std::env::var(CHILD) {
        let (_, check) = checks.iter().find(|(check, _)| *check == name).unwrap();
        check();
        return;
    }
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|argument| !argument.starts_with('-'))
        .collect();
    let mut failed = Vec::new();
    for (name, _) in checks {
        if !filters.is_empty() && !filters.iter().any(|filter| name.contains(filter.as_str())) {
            continue;
        }
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .env(CHILD, name)
            .status()
            .unwrap();
        println!(
            "test {name} ... {}",
            if status.success() { "ok" } else { "FAILED" }
        );
        if !status.success() {
            failed.push(name);
        }
    }
    assert!(failed.is_empty(), "failed: {failed:?}");
}
