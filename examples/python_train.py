"""dynagoal's trainer from Python: train FetchReach (about a minute), resume it for more epochs,
then run the saved policy in the Gymnasium env with stable-baselines3's `predict` shapes.

    scripts/python_install.sh            # once: builds and installs the package
    python examples/python_train.py [RUN_DIR]
"""

import shutil
import sys

import gymnasium as gym

import dynagoal

run_dir = sys.argv[1] if len(sys.argv) > 1 else "runs/python-train-example"
shutil.rmtree(run_dir, ignore_errors=True)

# The CLI's run: `dynagoal train --env FetchReach-v4 --epochs 4 --set ... --run-dir RUN_DIR`.
run = dynagoal.train(env="FetchReach-v4", epochs=4, run_dir=run_dir,
                     set={"schedule.cycles_per_epoch": 5})
print("test success per epoch:", run.metrics["test_success"])
# Continue it from its last checkpoint to 6 epochs (Ctrl-C in either call checkpoints and
# raises KeyboardInterrupt; resume the same way).
run = dynagoal.train(resume=run_dir, epochs=6)
print("summary:", run.summary)

policy = dynagoal.load_policy(run_dir)
env = gym.make("dynagoal/FetchReach-v4")
obs, info = env.reset(seed=1)
for _ in range(50):
    action, _ = policy.predict(obs)  # deterministic; a batch of observations gives a batch
    obs, reward, terminated, truncated, info = env.step(action)
print("one episode of the saved policy: is_success", info["is_success"])
