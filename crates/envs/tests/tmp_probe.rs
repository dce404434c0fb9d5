use dynagoal_core::{GoalEnv, GoalObservation, ResetOptions};
use dynagoal_envs::{AssetDir, make_ant_maze};
#[test]
fn probe() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/antmaze/AntMaze_UMaze-v5__random.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut env = make_ant_maze("AntMaze_UMaze-v5", &AssetDir::locate()).unwrap();
    let mut o = GoalObservation::for_spec(env.spec());
    let xy: Vec<f64> = serde_json::from_value(v["start_xy"].clone()).unwrap();
    let goal: Vec<f64> = serde_json::from_value(v["goal"].clone()).unwrap();
    env.reset(&ResetOptions { seed: Some(0), goal: Some(goal), initial_xy: Some([xy[0], xy[1]]) }, &mut o).unwrap();
    let actions: Vec<Vec<f32>> = serde_json::from_value(v["actions"].clone()).unwrap();
    for (t, a) in actions.iter().enumerate().take(30) {
        env.step(a, &mut o).unwrap();
        let want: Vec<f64> = serde_json::from_value(v["steps"][t + 1]["observation"].clone()).unwrap();
        let diffs: Vec<(usize, f64)> = o.observation.iter().zip(&want).enumerate().map(|(i, (a, b))| (i, a - b)).filter(|(_, d)| *d != 0.0).collect();
        println!("step {} ndiff {} {:?}", t + 1, diffs.len(), &diffs[..diffs.len().min(4)]);
    }
}
