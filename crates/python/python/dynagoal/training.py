"""The trainer from Python: ``dynagoal.train``, with the command line's semantics (the Rust
crate ``dynagoal-run`` is the run for both), and the run it returns.

    run = dynagoal.train(env="FetchReach-v4", goals="omega", epochs=5, run_dir="runs/reach")
    run.metrics["test_success"]          # one value per epoch, as a NumPy array
    run = dynagoal.train(resume="runs/reach", epochs=10)   # continue it to 10 epochs
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, Union

import gymnasium as gym
import numpy as np

from dynagoal import _dynagoal
from dynagoal._paths import assets_dir
from dynagoal.envs import kwargs_json
from dynagoal.external import ExternalEnv
from dynagoal.policy import Policy, load_policy

PathLike = Union[str, "os.PathLike[str]"]

#: ``RewardForm`` shapes, as Rust's core names them.
REWARD_SHAPES = (
    "sparse_negative",
    "sparse_zero_one",
    "dense_negative_distance",
    "dense_exp_negative_distance",
)


@dataclass(frozen=True)
class RewardForm:
    """The form of a Python env's reward, declared so that HER relabels in Rust instead of
    calling the env's ``compute_reward`` for every batch (which checks the declaration once, on
    the first batch). ``d`` is the distance between achieved and desired goal:
    ``sparse_negative`` is ``-(d > threshold)`` (Fetch), ``sparse_zero_one`` ``d <= threshold``
    (the mazes), ``dense_negative_distance`` ``-d``, ``dense_exp_negative_distance``
    ``exp(-d)``."""

    shape: str
    threshold: float

    def __post_init__(self) -> None:
        if self.shape not in REWARD_SHAPES:
            raise ValueError(f"unknown reward shape {self.shape!r}; shapes: {list(REWARD_SHAPES)}")


@dataclass
class Run:
    """A run directory and what it holds: the summary of a finished run, every epoch's metrics
    (``metrics.csv``) as NumPy arrays by column, and the resolved config's text."""

    run_dir: Path
    summary: dict[str, Any]
    metrics: dict[str, np.ndarray] = field(repr=False)
    config_toml: str = field(repr=False)

    @classmethod
    def load(cls, run_dir: PathLike) -> "Run":
        run_dir = Path(run_dir)
        summary_path = run_dir / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
        return cls(
            run_dir=run_dir,
            summary=summary,
            metrics=read_metrics(run_dir / "metrics.csv"),
            config_toml=(run_dir / "config.toml").read_text(),
        )

    def policy(self, seed: int = 0) -> Policy:
        """The run's saved policy (``dynagoal.load_policy``)."""
        return load_policy(self.run_dir, seed=seed)


def read_metrics(path: Path) -> dict[str, np.ndarray]:
    """``metrics.csv`` by column; ``NaN`` where a value is undefined."""
    if not path.is_file():
        return {}
    with path.open(newline="") as file:
        rows = list(csv.reader(file))
    if not rows:
        return {}
    header, values = rows[0], rows[1:]
    columns = {name: np.array([float(row[i]) for row in values]) for i, name in enumerate(header)}
    for name in ("epoch", "env_steps", "sim_warnings"):
        if name in columns:
            columns[name] = columns[name].astype(np.int64)
    return columns


def toml_value(value: Any) -> str:
    """A Python value as the TOML a ``--set key=value`` takes."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(item) for item in list(value)) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{key} = {toml_value(item)}" for key, item in value.items()) + "}"
    raise TypeError(f"set value {value!r} of type {type(value).__name__} has no TOML form")


def overrides(values: Mapping[str, Any] | None) -> list[str]:
    """``set={"agent.batch_size": 512}`` as the CLI's ``--set agent.batch_size=512``."""
    return [f"{key}={toml_value(value)}" for key, value in (values or {}).items()]


class Reporter:
    """What the Rust side reports to while a run trains: warnings as Python warnings, and,
    unless quiet, a progress bar (tqdm's, in terminals and notebooks, when tqdm is installed;
    else one line per epoch) and the epoch lines the CLI prints."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: Any = None
        self.total = 0

    def notice(self, kind: str, text: str) -> None:
        if kind == "warning":
            warnings.warn(text, RuntimeWarning, stacklevel=3)
        elif not self.quiet:
            print(text, file=sys.stderr)

    def started(self, info: dict[str, Any]) -> None:
        if self.quiet:
            return
        verb = "resuming" if info["resumed"] else "training"
        print(
            f"{verb} {info['env_id']} ({info['goals']} goals, seed {info['seed']}) -> "
            f"{info['run_dir']}",
            file=sys.stderr,
        )
        self.total = info["total_cycles"]
        try:
            from tqdm.auto import tqdm
        except ImportError:
            return
        self.bar = tqdm(total=self.total, initial=info["cycles_done"], unit="cycle")

    def cycle(self, done: int) -> None:
        if self.bar is not None:
            self.bar.update(done - self.bar.n)

    def epoch(self, row: dict[str, float]) -> None:
        if self.quiet:
            return
        line = (
            f"epoch {int(row['epoch']):>3}  env_steps {int(row['env_steps']):>8}  "
            f"test_success {row['test_success']:.3f}  train_success {row['train_success']:.3f}  "
            f"critic_loss {row.get('critic_loss', math.nan):.4f}  "
            f"mean_q {row.get('mean_q', math.nan):.2f}  "
            f"{row['env_steps_per_s']:.0f} steps/s"
        )
        if self.bar is not None:
            self.bar.set_postfix(test=f"{row['test_success']:.3f}", refresh=False)
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def train(
    env: str | Callable[[], gym.Env] | None = None,
    *,
    goals: str | None = None,
    algo: str | None = None,
    preset: str | Sequence[str] | None = None,
    config: PathLike | None = None,
    set: Mapping[str, Any] | None = None,
    seed: int = 0,
    epochs: int | None = None,
    run_dir: PathLike | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    label: str | None = None,
    resume: PathLike | None = None,
    reward: RewardForm | None = None,
    quiet: bool = False,
    tensorboard: bool = True,
) -> Run:
    """Trains a goal-conditioned agent, as ``dynagoal train`` does, and returns the finished run.

    ``env``: a registered id (``"FetchPush-v4"``; ``dynagoal.registered_ids()``), or a callable
    returning a Gymnasium GoalEnv (your own env; called once per rollout thread and a few times
    more; ``reward`` may declare its reward's form). ``goals``: ``env`` (default), ``ddf``,
    ``mega`` or ``omega``. ``algo``: ``ddpg``, ``sac`` or ``tqc`` (rl-zoo's recipe, applied before
    ``preset`` and ``set``). ``preset``: overlays of ``configs/presets/`` or task configs of
    ``configs/`` by name, in order. ``config``: a TOML file instead of the task's preset.
    ``set``: config values by dotted key, e.g. ``{"agent.batch_size": 512}``. ``run_dir``:
    default ``runs/<env>__<goals>__seed<S>__<UTC time>/``. ``env_kwargs``: Gymnasium's keyword
    arguments of a registered env.

    ``resume=RUN_DIR`` continues a run from its last checkpoint (its settings come from its
    ``config.toml``); with ``epochs=N`` it extends the run to N epochs; ``set`` may change only
    what leaves results alone (epochs, threads, checkpoint interval); a run of your own env needs
    ``env`` again.

    Ctrl-C finishes the current cycle, writes a checkpoint and raises ``KeyboardInterrupt``.
    Bad input raises ``ValueError`` / ``TypeError`` naming it; an env that raises while training
    stops the run with ``RuntimeError`` (the env's exception is its cause).
    """
    external = None
    if callable(env) and not isinstance(env, str) or isinstance(env, gym.Env):
        external = ExternalEnv(env)  # type: ignore[arg-type]
    elif env is not None and not isinstance(env, str):
        raise TypeError(
            f"env must be a registered id or a callable returning a GoalEnv, got "
            f"{type(env).__name__}"
        )
    if resume is not None:
        given = {
            "goals": goals,
            "algo": algo,
            "preset": preset,
            "config": config,
            "run_dir": run_dir,
            "env_kwargs": env_kwargs,
            "label": label,
            "reward": reward,
        }
        conflicting = [name for name, value in given.items() if value is not None]
        if isinstance(env, str):
            conflicting.insert(0, "env")
        if conflicting:
            raise ValueError(
                f"resume= takes its settings from the run's config.toml; {', '.join(conflicting)} "
                "cannot be given with it (only epochs, set for epochs, threads and checkpoint "
                "interval, and the env of a run of your own env)"
            )
    elif env is None:
        raise ValueError("env is required (a registered id or a GoalEnv callable), or resume=")
    if reward is not None and external is None:
        raise ValueError("reward= declares the reward of your own env; registered envs know theirs")
    if reward is not None and not isinstance(reward, RewardForm):
        raise TypeError(f"reward must be a dynagoal.RewardForm, got {type(reward).__name__}")
    presets = [preset] if isinstance(preset, str) else list(preset or [])
    request = {
        "env_id": env if isinstance(env, str) else None,
        "external": external,
        "reward": None if reward is None else (reward.shape, float(reward.threshold)),
        "goals": goals,
        "algo": algo,
        "seed": int(seed),
        "config": None if config is None else os.fspath(config),
        "presets": presets,
        "overrides": overrides(set),
        "epochs": None if epochs is None else int(epochs),
        "env_kwargs_json": None if env_kwargs is None else kwargs_json(dict(env_kwargs)),
        "label": label,
        "run_dir": None if run_dir is None else os.fspath(run_dir),
        "resume": None if resume is None else os.fspath(resume),
        "tensorboard": bool(tensorboard),
        # Runs of registered envs (and resumed runs, which may be of one) load their models.
        "assets_dir": assets_dir() if external is None else None,
    }
    reporter = Reporter(quiet)
    try:
        summary = _dynagoal.train(request, reporter)
    finally:
        reporter.close()
    run = Run.load(summary["run_dir"])
    run.summary = {key: value for key, value in summary.items() if key != "run_dir"}
    return run
