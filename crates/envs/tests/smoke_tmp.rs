use dynagoal_core::{GoalObservation, ResetOptions};
#[test]
fn smoke() {
    let assets = dynagoal_envs::AssetDir::locate();
    for id in dynagoal_envs::valid_ids().into_iter().filter(|i| i.starts_with("Fetch")) {
        let mut env = dynagoal_envs::make(&id, &assets).unwrap();
        let mut obs = GoalObservation::for_spec(env.spec());
        env.reset(&ResetOptions { seed: Some(0), ..Default::default() }, &mut obs).unwrap();
        println!("{id} {:?} {:?}", obs.observation, obs.desired_goal);
        let t = std::time::Instant::now();
        for _ in 0..100 { env.step(&[0.3, -0.2, 0.1, 0.5], &mut obs).unwrap(); }
        println!("{id} {:.0} steps/s {:?}", 100.0 / t.elapsed().as_secs_f64(), &obs.observation[..6]);
    }
}
