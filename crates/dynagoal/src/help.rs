//! Worked examples at the end of every subcommand's `--help`, kept in one table so that a test
//! can parse each one: an example that stops matching the options fails the build's tests.

use clap::Command;

/// (subcommand path, [(what it does, the command line)]).
type Examples = (
    &'static [&'static str],
    &'static [(&'static str, &'static str)],
);

const EXAMPLES: &[Examples] = &[
    (
        &[],
        &[
            (
                "Train a FetchPush policy (about 17 min on 2 cores)",
                "dynagoal train --env FetchPush-v4 --goals env --seed 0",
            ),
            (
                "Evaluate it and watch three episodes",
                "dynagoal eval runs/my_run --episodes 3 --video push.gif",
            ),
            ("Tab completion for bash", "dynagoal completions bash"),
        ],
    ),
    (
        &["train"],
        &[
            (
                "Train FetchPush with the env's own goals (HER baseline)",
                "dynagoal train --env FetchPush-v4 --goals env --seed 0",
            ),
            (
                "The paper's DDF curriculum on the baselines 1-worker recipe, 50 epochs",
                "dynagoal train --env FetchPush-v4 --goals ddf --preset her_1_worker --epochs 50",
            ),
            (
                "TQC + HER (rl-zoo's Fetch recipe) with MEGA's curriculum",
                "dynagoal train --env FetchReach-v4 --algo tqc --goals mega --epochs 3",
            ),
        ],
    ),
    (
        &["eval"],
        &[
            (
                "Success rate with its 95% interval over 200 episodes",
                "dynagoal eval runs/my_run --episodes 200",
            ),
            (
                "Watch the policy: 3 episodes as an animated GIF",
                "dynagoal eval runs/my_run --episodes 3 --video push.gif",
            ),
            (
                "Machine-readable result",
                "dynagoal eval runs/my_run --episodes 100 --json",
            ),
        ],
    ),
    (
        &["plot"],
        &[
            (
                "Learning curves of a sweep",
                "dynagoal plot curves sweeps/push",
            ),
            (
                "Goals the DDF proposed",
                "dynagoal plot goals runs/my_ddf_run",
            ),
        ],
    ),
    (
        &["plot", "curves"],
        &[
            (
                "Every run under a directory",
                "dynagoal plot curves sweeps/push",
            ),
            (
                "Two sweeps in one figure",
                "dynagoal plot curves sweeps/push sweeps/reach",
            ),
        ],
    ),
    (
        &["plot", "goals"],
        &[(
            "Goal snapshots of a --goals ddf run (writes goals.png into it)",
            "dynagoal plot goals runs/my_ddf_run",
        )],
    ),
    (
        &["plot", "coverage"],
        &[
            (
                "A fixed-start maze run's coverage at four epochs (writes coverage.png into it)",
                "dynagoal plot coverage runs/my_maze_run",
            ),
            (
                "Chosen epochs",
                "dynagoal plot coverage runs/my_maze_run --epochs 0,4,9",
            ),
        ],
    ),
    (
        &["report"],
        &[
            ("A Markdown table of a sweep", "dynagoal report sweeps/push"),
            (
                "Report env steps to 20% and 70% success",
                "dynagoal report sweeps/push --threshold-low 0.2 --threshold-high 0.7",
            ),
        ],
    ),
    (
        &["sweep"],
        &[
            (
                "Two methods x four seeds, two runs at a time",
                "dynagoal sweep --envs FetchPush-v4 --goals env,ddf --seeds 0-3 --out sweeps/push --jobs 2",
            ),
            (
                "Re-run to resume or extend it to 80 epochs",
                "dynagoal sweep --envs FetchPush-v4 --goals env,ddf --seeds 0-3 --epochs 80 --out sweeps/push",
            ),
            (
                "Every method as one Slurm job array, 4 hours a cell",
                "dynagoal sweep --envs FetchPush-v4 --goals env,ddf,mega,omega --seeds 0-3 --out sweeps/push --launcher slurm --time 04:00:00",
            ),
        ],
    ),
    (
        &["sweep", "status"],
        &[(
            "Which cells finished, run, wait in the queue or failed",
            "dynagoal sweep status sweeps/push",
        )],
    ),
    (
        &["env"],
        &[
            ("The environment ids", "dynagoal env list"),
            (
                "A random episode of a maze as a GIF",
                "dynagoal env render --env AntMaze_UMaze-v5 --seed 1 --video maze.gif",
            ),
            (
                "Replay actions and print each state as JSON",
                "dynagoal env rollout --env FetchPush-v4 --seed 1 --actions actions.txt",
            ),
        ],
    ),
    (&["env", "list"], &[("Every id", "dynagoal env list")]),
    (
        &["env", "rollout"],
        &[
            (
                "Replay an action file",
                "dynagoal env rollout --env FetchPush-v4 --seed 1 --actions actions.txt",
            ),
            (
                "Actions from stdin, with the block and goal placed",
                "dynagoal env rollout --env FetchPush-v4 --object-xy 1.3,0.8 --goal 1.4,0.7,0.42 --actions -",
            ),
        ],
    ),
    (
        &["env", "render"],
        &[
            (
                "A random episode of FetchPush, 320 x 240",
                "dynagoal env render --env FetchPush-v4 --seed 0 --video push.gif --width 320 --height 240",
            ),
            (
                "Scripted actions, rendered at 10 frames a second",
                "dynagoal env render --env FetchPush-v4 --actions actions.txt --video push.gif --fps 10",
            ),
        ],
    ),
    (
        &["bench"],
        &[
            ("Env steps/s beside the Python envs", "dynagoal bench env"),
            (
                "Training throughput of one task",
                "dynagoal bench train --env FetchReach-v4",
            ),
        ],
    ),
    (
        &["bench", "env"],
        &[
            (
                "Two tasks, no Python comparison",
                "dynagoal bench env --env FetchPush-v4,FetchReach-v4 --python none",
            ),
            (
                "Longer, repeated measurements",
                "dynagoal bench env --steps 20000 --repeats 5",
            ),
        ],
    ),
    (
        &["bench", "train"],
        &[
            (
                "Training throughput of FetchReach",
                "dynagoal bench train --env FetchReach-v4",
            ),
            (
                "FetchPush's 1-worker recipe beside stable-baselines3's, in one run",
                "dynagoal bench train --preset her_1_worker --schedules sequential --sb3 \"$(scripts/torch_reference_venv.sh)\"",
            ),
        ],
    ),
    (
        &["completions"],
        &[
            (
                "Bash, for this session: source <(dynagoal completions bash)",
                "dynagoal completions bash",
            ),
            (
                "Zsh: save as _dynagoal in a directory on $fpath",
                "dynagoal completions zsh",
            ),
            (
                "Fish: save as ~/.config/fish/completions/dynagoal.fish",
                "dynagoal completions fish",
            ),
        ],
    ),
];

/// Appends the examples to every subcommand's help.
pub fn with_examples(mut command: Command) -> Command {
    for (path, examples) in EXAMPLES {
        command = add(command, path, examples);
    }
    command
}

fn add(command: Command, path: &[&str], examples: &[(&str, &str)]) -> Command {
    match path {
        [] => {
            let mut text = String::from("Examples:");
            for (what, line) in examples {
                text.push_str(&format!("\n  # {what}\n  {line}"));
            }
            command.after_help(text)
        }
        [first, rest @ ..] => command.mut_subcommand(*first, |sub| add(sub, rest, examples)),
    }
}

#[cfg(test)]
pub fn example_lines() -> impl Iterator<Item = (&'static [&'static str], &'static str)> {
    EXAMPLES
        .iter()
        .flat_map(|(path, examples)| examples.iter().map(move |(_, line)| (*path, *line)))
}
