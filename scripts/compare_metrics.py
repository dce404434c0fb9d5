#!/usr/bin/env python3
"""Compares two metrics.csv files cell by cell, ignoring the columns that measure time
(wall_time_s, env_steps_per_s, *_time_s): a refactor that must not change results passes it.

usage: scripts/compare_metrics.py BEFORE/metrics.csv AFTER/metrics.csv
Exit status 0 when every other cell is byte-identical, 1 otherwise (each difference printed)."""

import csv
import sys


def timing(column):
    return column in ("wall_time_s", "env_steps_per_s") or column.endswith("_time_s")


def main(before_path, after_path):
    with open(before_path, newline="") as f:
        before = list(csv.reader(f))
    with open(after_path, newline="") as f:
        after = list(csv.reader(f))
    if before[0] != after[0]:
        print(f"headers differ:\n  {before[0]}\n  {after[0]}")
        return 1
    if len(before) != len(after):
        print(f"{len(before) - 1} rows vs {len(after) - 1}")
        return 1
    differences = 0
    for row, (old, new) in enumerate(zip(before[1:], after[1:]), start=1):
        for column, a, b in zip(before[0], old, new):
            if not timing(column) and a != b:
                print(f"row {row} {column}: {a} vs {b}")
                differences += 1
    compared = sum(not timing(c) for c in before[0])
    print(f"{len(before) - 1} rows x {compared} columns compared: {differences} differences")
    return 1 if differences else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
