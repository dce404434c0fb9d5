#!/usr/bin/env python3
"""Records one SAC update and one TQC update computed by PyTorch autograd, as stable-baselines3's
`SAC.train` and sb3-contrib's `TQC.train` compute them, for fixed small networks, a fixed batch
and fixed reparameterisation noise: the fixture crates/learn/src/sac/torch_reference.json that
`cargo test -p dynagoal-learn sac::tests::torch_reference` replays through the Rust update.

usage: scripts/torch_reference_venv.sh  (prints a python with torch)
       "$(scripts/torch_reference_venv.sh)" scripts/record_sac_reference.py

The losses follow sb3's code path step by step (temperature loss and step, targets from the
target critics at a' ~ pi(s'), critic loss and step, actor loss through the *updated* critics,
actor step, Polyak step); gradients come from autograd in float64. Two choices are ours and are
applied here too, so that the comparison isolates the loss and gradient maths: Adam is
baselines' (epsilon added to the uncorrected sqrt(v), docs/implementation-notes.md), and the
flat parameter layout is ours (per layer the `inputs x outputs` weight, row-major, then the bias).
"""

import json
import math
import pathlib

import numpy as np
import torch

torch.set_default_dtype(torch.float64)

INPUT_DIM, ACTION_DIM, BATCH = 5, 2, 8
HIDDEN = [16, 12]
CRITICS = 2
MAX_ACTION = 2.0
DISCOUNT = 0.9
TAU = 0.05
LEARNING_RATE = 1e-3
INITIAL_TEMPERATURE = 0.3
TARGET_ENTROPY = -float(ACTION_DIM)
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
TANH_EPSILON = 1e-6
QUANTILES, DROP_PER_CRITIC = 5, 2
BETA1, BETA2, ADAM_EPSILON = 0.9, 0.999, 1e-8

rng = np.random.default_rng(2026)


def f32(values):
    """Values as the f32 the Rust side holds, widened back to f64."""
    return np.asarray(values, dtype=np.float32).astype(np.float64)


def network(sizes):
    """Random weights (`inputs x outputs`) and non-zero biases, rounded to f32."""
    return [
        (
            torch.tensor(f32(rng.normal(0.0, 1.0 / math.sqrt(a), (a, b))), requires_grad=True),
            torch.tensor(f32(rng.normal(0.0, 0.1, b)), requires_grad=True),
        )
        for a, b in zip(sizes[:-1], sizes[1:])
    ]


def forward(layers, x):
    for index, (weight, bias) in enumerate(layers):
        x = x @ weight + bias
        if index + 1 < len(layers):
            x = torch.relu(x)
    return x


def flat(layers):
    return [v for w, b in layers for v in (*w.detach().flatten().tolist(), *b.detach().tolist())]


def flat_gradient(layers):
    return [
        v for w, b in layers for v in (*w.grad.flatten().tolist(), *b.grad.tolist())
    ]


def adam_step(parameters):
    """baselines' Adam, first step from zero moments."""
    with torch.no_grad():
        step_size = LEARNING_RATE * math.sqrt(1 - BETA2) / (1 - BETA1)
        for p in parameters:
            m = (1 - BETA1) * p.grad
            v = (1 - BETA2) * p.grad * p.grad
            p -= step_size * m / (v.sqrt() + ADAM_EPSILON)


def squashed_sample(actor, inputs, noise):
    """sb3's SquashedDiagGaussianDistribution: rsample, tanh, log-prob with the correction."""
    out = forward(actor, inputs)
    mean, log_std = out[:, :ACTION_DIM], out[:, ACTION_DIM:]
    log_std = torch.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX)
    std = log_std.exp()
    gaussian = mean + std * noise
    y = torch.tanh(gaussian)
    log_prob = torch.distributions.Normal(mean, std).log_prob(gaussian).sum(dim=1)
    log_prob = log_prob - torch.log(1 - y * y + TANH_EPSILON).sum(dim=1)
    return y, log_prob


def quantile_huber_loss(current, target):
    """sb3-contrib's quantile_huber_loss, sum_over_quantiles=False: current (batch, N, M),
    target (batch, 1, kept)."""
    delta = target.unsqueeze(-2) - current.unsqueeze(-1)
    absolute = delta.abs()
    huber = torch.where(absolute > 1, absolute - 0.5, 0.5 * delta**2)
    fractions = (torch.arange(QUANTILES, dtype=torch.float64) + 0.5) / QUANTILES
    fractions = fractions.view(1, 1, -1, 1)
    return (torch.abs(fractions - (delta.detach() < 0).double()) * huber).mean()


def record(algorithm):
    outputs = 1 if algorithm == "sac" else QUANTILES
    actor = network([INPUT_DIM, *HIDDEN, 2 * ACTION_DIM])
    critics = [network([INPUT_DIM + ACTION_DIM, *HIDDEN, outputs]) for _ in range(CRITICS)]
    targets = [network([INPUT_DIM + ACTION_DIM, *HIDDEN, outputs]) for _ in range(CRITICS)]
    log_alpha = torch.tensor([math.log(np.float32(INITIAL_TEMPERATURE))], requires_grad=True)
    with torch.no_grad():
        log_alpha.copy_(torch.tensor(f32([log_alpha.item()])))
    inputs = torch.tensor(f32(rng.normal(0, 1, (BATCH, INPUT_DIM))))
    next_inputs = torch.tensor(f32(rng.normal(0, 1, (BATCH, INPUT_DIM))))
    actions = torch.tensor(f32(rng.uniform(-MAX_ACTION, MAX_ACTION, (BATCH, ACTION_DIM))))
    rewards = torch.tensor(f32(rng.choice([-1.0, 0.0], BATCH)))
    mask = torch.ones(BATCH)
    mask[3] = 0.0
    noise = torch.tensor(f32(rng.normal(0, 1, (BATCH, ACTION_DIM))))
    next_noise = torch.tensor(f32(rng.normal(0, 1, (BATCH, ACTION_DIM))))
    before = {
        "actor": flat(actor),
        "critics": [flat(c) for c in critics],
        "target_critics": [flat(t) for t in targets],
        "log_temperature": log_alpha.item(),
    }

    # 1. The sample of pi(s) and the temperature loss, with the pre-step alpha elsewhere.
    actions_pi, log_prob = squashed_sample(actor, inputs, noise)
    alpha = log_alpha.detach().exp()
    temperature_loss = -(log_alpha * (log_prob + TARGET_ENTROPY).detach()).mean()
    temperature_loss.backward()
    temperature_gradient = log_alpha.grad.item()
    adam_step([log_alpha])

    # 2. Targets from the target critics at a' ~ pi(s').
    with torch.no_grad():
        next_actions, next_log_prob = squashed_sample(actor, next_inputs, next_noise)
        next_input = torch.cat([next_inputs, next_actions], dim=1)
        next_values = torch.stack([forward(t, next_input) for t in targets], dim=1)
        if algorithm == "sac":
            next_q = next_values.min(dim=1).values.squeeze(-1)
            td_target = rewards + mask * DISCOUNT * (next_q - alpha * next_log_prob)
        else:
            pooled, _ = torch.sort(next_values.reshape(BATCH, -1))
            kept = pooled[:, : CRITICS * (QUANTILES - DROP_PER_CRITIC)]
            td_target = rewards[:, None] + mask[:, None] * DISCOUNT * (
                kept - alpha * next_log_prob[:, None]
            )

    # 3. Critic loss and step.
    critic_input = torch.cat([inputs, actions / MAX_ACTION], dim=1)
    current = torch.stack([forward(c, critic_input) for c in critics], dim=1)
    if algorithm == "sac":
        critic_loss = 0.5 * sum(
            torch.nn.functional.mse_loss(current[:, k, 0], td_target) for k in range(CRITICS)
        )
    else:
        critic_loss = quantile_huber_loss(current, td_target.unsqueeze(1))
    critic_loss.backward()
    critic_gradients = [flat_gradient(c) for c in critics]
    adam_step([p for c in critics for layer in c for p in layer])
    for c in critics:
        for layer in c:
            for p in layer:
                p.grad = None

    # 4. Actor loss through the updated critics, and step.
    policy_input = torch.cat([inputs, actions_pi], dim=1)
    values_pi = torch.stack([forward(c, policy_input) for c in critics], dim=1)
    if algorithm == "sac":
        q_pi = values_pi.min(dim=1).values.squeeze(-1)
    else:
        q_pi = values_pi.mean(dim=2).mean(dim=1)
    actor_loss = (alpha * log_prob - q_pi).mean()
    for p in (p for layer in actor for p in layer):
        p.grad = None
    actor_loss.backward()
    actor_gradient = flat_gradient(actor)
    adam_step([p for layer in actor for p in layer])

    # 5. Polyak step of the targets.
    with torch.no_grad():
        for target, critic in zip(targets, critics):
            for (tw, tb), (cw, cb) in zip(target, critic):
                tw.mul_(1 - TAU).add_(TAU * cw)
                tb.mul_(1 - TAU).add_(TAU * cb)

    return {
        "algorithm": algorithm,
        "before": before,
        "batch": {
            "inputs": inputs.flatten().tolist(),
            "actions": actions.flatten().tolist(),
            "rewards": rewards.tolist(),
            "next_inputs": next_inputs.flatten().tolist(),
            "bootstrap_mask": mask.tolist(),
            "noise": noise.flatten().tolist(),
            "next_noise": next_noise.flatten().tolist(),
        },
        "statistics": {
            "critic_loss": critic_loss.item(),
            "actor_loss": actor_loss.item(),
            "mean_q": q_pi.mean().item(),
            "temperature": alpha.item(),
            "temperature_loss": temperature_loss.item(),
            "entropy": -log_prob.mean().item(),
        },
        "gradients": {
            "temperature": temperature_gradient,
            "critics": critic_gradients,
            "actor": actor_gradient,
        },
        "after": {
            "actor": flat(actor),
            "critics": [flat(c) for c in critics],
            "target_critics": [flat(t) for t in targets],
            "log_temperature": log_alpha.item(),
        },
    }


def main():
    fixture = {
        "torch_version": torch.__version__,
        "dimensions": {
            "input_dim": INPUT_DIM,
            "action_dim": ACTION_DIM,
            "batch": BATCH,
            "hidden": HIDDEN,
            "critics": CRITICS,
            "quantiles": QUANTILES,
            "top_quantiles_to_drop_per_critic": DROP_PER_CRITIC,
        },
        "settings": {
            "max_action": MAX_ACTION,
            "discount": DISCOUNT,
            "tau": TAU,
            "learning_rate": LEARNING_RATE,
            "initial_temperature": INITIAL_TEMPERATURE,
        },
        "updates": [record("sac"), record("tqc")],
    }
    path = pathlib.Path(__file__).resolve().parent.parent / "crates/learn/src/sac/torch_reference.json"
    path.write_text(json.dumps(fixture) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
