"""CPU time of one actor minibatch step (with its mirror batch) against the minibatch size.

How much of a PPO update step of the morphology actor (``objectives.rl.networks.Actor``, 3 x 128
tanh; fused Adam, gradient
clipping, the observations and their mirror images in one forward pass) is fixed per-step
overhead and how much grows with the minibatch: the question whether splitting a minibatch
over several processes could shorten the update (issue 12). One thread, best of 5 rounds of 50
steps each, after 20 warm-up steps::

  python benchmarks/update_step_size.py
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import nn

from objectives.rl.networks import Actor


def step_seconds(minibatch: int, obs_dim: int, act_dim: int, rounds: int = 5) -> float:
    """Best CPU seconds of one step over ``rounds`` rounds of 50."""
    torch.manual_seed(0)
    actor = Actor(obs_dim, act_dim, (128, 128, 128), init_log_std=-0.5)
    optimizer = torch.optim.Adam(actor.parameters(), lr=3e-4, fused=True)
    x = torch.randn(2 * minibatch, obs_dim)
    target = torch.randn(minibatch, act_dim)

    def step() -> None:
        out = actor(x)
        mean, mirrored = out[:minibatch], out[minibatch:]
        loss = (mean - target).pow(2).mean() + (mean - mirrored).pow(2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(list(actor.parameters()), 0.5, foreach=True)
        optimizer.step()

    for _ in range(20):
        step()
    best = float("inf")
    for _ in range(rounds):
        start = time.process_time()
        for _ in range(50):
            step()
        best = min(best, (time.process_time() - start) / 50)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="32,64,128,256,512,1024")
    parser.add_argument("--obs-dim", type=int, default=43, help="morphology: 43")
    parser.add_argument("--act-dim", type=int, default=15, help="morphology: 15")
    args = parser.parse_args()
    torch.set_num_threads(1)
    with open("/proc/loadavg") as f:
        print("load average:", " ".join(f.read().split()[:3]))
    print("| minibatch (+ its mirror batch) | ms CPU per actor step |")
    print("|---:|---:|")
    for size in (int(s) for s in args.sizes.split(",")):
        ms = 1e3 * step_seconds(size, args.obs_dim, args.act_dim)
        print(f"| {size} | {ms:.2f} |")


if __name__ == "__main__":
    main()
