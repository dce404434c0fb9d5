#!/usr/bin/env python3
"""A scripted FetchPush-v4 controller, for a figure without a trained policy.

Closed loop on the observation (grip_pos = obs[0:3], object_pos = obs[3:6], goal = desired_goal):
go above the point behind the block (seen from the goal), lower to the block's height, push it
along the line to the goal. Each step replays the actions so far through `dynagoal env rollout`
(the env is deterministic under a seed), so the printed action file reproduces the episode:

    scripts/scripted_push.py --seed 4 > push.actions
    dynagoal env render --env FetchPush-v4 --seed 4 --actions push.actions --video push.gif
"""
import argparse, json, math, subprocess

STEP = 0.05  # metres per unit action (FetchEnv's position action scale)


def clip(value):
    return max(-1.0, min(1.0, value))


def towards(grip, target, gain=1.0):
    return [clip(gain * (t - g) / STEP) for g, t in zip(grip, target)]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--dynagoal", default="target/release/dynagoal")
    args = parser.parse_args()
    actions = []
    phase = "above"
    for _ in range(args.steps):
        text = "".join(" ".join(f"{v:.4f}" for v in a) + "\n" for a in actions)
        lines = subprocess.run(
            [args.dynagoal, "env", "rollout", "--env", "FetchPush-v4", "--seed", str(args.seed), "--actions", "-"],
            input=text, capture_output=True, text=True, check=True,
        ).stdout.splitlines()
        state = json.loads(lines[-1])
        grip, block, goal = state["observation"][0:3], state["observation"][3:6], state["desired_goal"]
        dx, dy = goal[0] - block[0], goal[1] - block[1]
        norm = math.hypot(dx, dy) or 1.0
        ux, uy = dx / norm, dy / norm
        behind = [block[0] - 0.07 * ux, block[1] - 0.07 * uy]
        if phase == "above":
            target = behind + [block[2] + 0.06]
            if math.dist(grip[:2], behind) < 0.01:
                phase = "lower"
        if phase == "lower":
            target = behind + [block[2]]
            if abs(grip[2] - block[2]) < 0.01:
                phase = "push"
        if phase == "push":
            # Aim past the goal along the push line, correcting the block's drift sideways.
            lead = [goal[0] - 0.03 * ux, goal[1] - 0.03 * uy]
            target = [lead[0] + (grip[0] - block[0]) * 0.5, lead[1] + (grip[1] - block[1]) * 0.5, block[2]]
            action = towards(grip, target, gain=0.5)
            if norm < 0.02:
                action = [0.0, 0.0, 0.0]
            actions.append(action + [0.0])
            continue
        actions.append(towards(grip, target) + [0.0])
    for a in actions:
        print(" ".join(f"{v:.4f}" for v in a))


if __name__ == "__main__":
    main()
