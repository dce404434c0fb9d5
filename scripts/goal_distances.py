#!/usr/bin/env python3
"""Per-epoch goal distances of an experiment directory (the paper's Figures 4-5 in numbers).

For each method (the run's `label`, else its `goals`) and epoch, averaged over seeds:
  p50     goals_distance_p50 from metrics.csv: median distance from each training episode's
          initial achieved goal to its training goal;
  reached goals_reached_once: share of training episodes whose goal was reached at some step;
  snap    from goals.csv: mean distance of the snapshot's proposed goals (env goals for `env`)
          from the snapshot's initial achieved goal (the gripper for Reach: the paper's Figure 5
          measure; the object for Push).
Standard library only.  Usage: scripts/goal_distances.py results/fetch_reach [--epochs 5,10,50]
(--epochs: only these epochs, numbered from 1 as in the table; default every epoch).
"""
import argparse, csv, math, os, tomllib
from collections import defaultdict

def runs(root):
    for dirpath, _, files in os.walk(root):
        if "metrics.csv" in files and "config.toml" in files:
            yield dirpath

def method_of(run):
    with open(os.path.join(run, "config.toml"), "rb") as f:
        config = tomllib.load(f)
    return config.get("label") or config["goals"]

def snapshot_distances(run):
    path = os.path.join(run, "goals.csv")
    if not os.path.exists(path):
        return {}
    origin, sums = {}, defaultdict(list)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    kinds = {row["kind"] for row in rows}
    wanted = "proposed_goal" if "proposed_goal" in kinds else "env_goal"
    # Distances from the snapshot's initial achieved goal (the gripper for Reach, the object for
    # Push and PickAndPlace, the robot for the mazes); the gripper where no achieved goal is listed.
    origin_kind = "initial_achieved_goal" if "initial_achieved_goal" in kinds else "initial_gripper"
    for row in rows:
        point = [float(row[k]) for k in "xyz" if row[k] != ""]
        epoch = int(row["epoch"])
        if row["kind"] == origin_kind and epoch not in origin:
            origin[epoch] = point
    for row in rows:
        point = [float(row[k]) for k in "xyz" if row[k] != ""]
        epoch = int(row["epoch"])
        if row["kind"] == wanted and epoch in origin:
            sums[epoch].append(math.dist(point, origin[epoch]))
    return {epoch: sum(d) / len(d) for epoch, d in sums.items() if d}

parser = argparse.ArgumentParser(description="Per-epoch goal distances of an experiment directory.")
parser.add_argument("root")
parser.add_argument("--epochs", help="comma-separated epochs to show, numbered from 1")
args = parser.parse_args()

table = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
for run in runs(args.root):
    method = method_of(run)
    with open(os.path.join(run, "metrics.csv")) as f:
        for row in csv.DictReader(f):
            epoch = int(row["epoch"])
            for key in ("goals_distance_p50", "goals_reached_once", "goals_proposed_fraction"):
                if key in row and row[key] not in ("", "NaN"):
                    table[method][epoch][key].append(float(row[key]))
    for epoch, distance in snapshot_distances(run).items():
        table[method][epoch]["snap"].append(distance)

def mean(values):
    return f"{sum(values) / len(values):.3f}" if values else "—"

epochs = sorted({e for m in table.values() for e in m})
if args.epochs:
    shown = {int(e) - 1 for e in args.epochs.split(",") if e.strip()}
    epochs = [e for e in epochs if e in shown]
print("| method | quantity | " + " | ".join(f"epoch {e + 1}" for e in epochs) + " |")
print("|---|---|" + "---|" * len(epochs))
for method in sorted(table):
    for key, name in (("goals_distance_p50", "training-goal distance p50 (m)"),
                      ("snap", "snapshot goals' mean distance from s0 (m)"),
                      ("goals_proposed_fraction", "share of episodes with a proposed goal"),
                      ("goals_reached_once", "training goal reached once")):
        print(f"| {method} | {name} | " + " | ".join(mean(table[method][e][key]) for e in epochs) + " |")
