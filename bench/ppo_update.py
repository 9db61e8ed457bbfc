#!/usr/bin/env python3
"""The PPO minibatch update of egodrive's actor-critic in PyTorch (CPU), for comparison with
`egodrive-hpo bench ppo` (burn): the same network (DESIGN §4), loss (per-dimension clipped
surrogate, clipped value loss, entropy bonus), minibatch and Adam (eps 1e-8).

Prints one JSON object: samples/s and ms per minibatch. Run through bench/ppo_compare.sh,
which runs both in the same session.
"""
import argparse
import json
import math
import statistics
import time

import torch
from torch import nn

HALF_LN_TAU = 0.5 * math.log(2 * math.pi)


class ActorCritic(nn.Module):
    def __init__(self, side, c1, c2, hidden):
        super().__init__()
        self.conv1 = nn.Conv2d(3, c1, 8, stride=4)
        self.conv2 = nn.Conv2d(c1, c2, 4, stride=2)
        s1 = (side - 8) // 4 + 1
        s2 = (s1 - 4) // 2 + 1
        flat = s2 * s2 * c2
        self.actor = nn.Sequential(nn.Linear(flat, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                   nn.Linear(hidden, 12))
        self.log_std = nn.Parameter(torch.full((12,), -1.6))
        self.critic = nn.Sequential(nn.Linear(flat, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                    nn.Linear(hidden, 1))

    def forward(self, x):
        x = torch.relu(self.conv1(x))
        x = torch.relu(self.conv2(x))
        flat = x.permute(0, 2, 3, 1).flatten(1)
        return self.actor(flat), self.log_std.clamp(-20, 2), self.critic(flat).squeeze(1)


def ppo_loss(model, x, actions, old_logp, adv, ret, old_v, eps=0.2, beta=1e-3):
    mean, log_std, v = model(x)
    logp = -0.5 * ((actions - mean) / log_std.exp()) ** 2 - log_std - HALF_LN_TAU
    ratio = (logp - old_logp).exp()
    a = adv.unsqueeze(1)
    policy = -torch.min(ratio * a, ratio.clamp(1 - eps, 1 + eps) * a).mean()
    v_clip = old_v + (v - old_v).clamp(-eps, eps)
    value = torch.max((ret - v) ** 2, (ret - v_clip) ** 2).mean()
    entropy = (log_std + HALF_LN_TAU + 0.5).sum()
    return policy + 0.5 * value - beta * entropy


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--side", type=int, default=42)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--c1", type=int, default=16)
    p.add_argument("--c2", type=int, default=32)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    model = ActorCritic(a.side, a.c1, a.c2, a.hidden)
    opt = torch.optim.Adam(model.parameters(), lr=3e-4, eps=1e-8)
    b = a.batch
    x = torch.randint(0, 256, (b, 3, a.side, a.side)).float() / 255.0
    u = lambda *s: torch.rand(*s) * 2 - 1
    batch = (x, u(b, 12), u(b, 12), u(b), u(b), u(b))

    def step():
        opt.zero_grad(set_to_none=True)
        ppo_loss(model, *batch).backward()
        opt.step()

    for _ in range(2):
        step()
    times = []
    t = time.perf_counter()
    for _ in range(a.iterations):
        t0 = time.perf_counter()
        step()
        times.append((time.perf_counter() - t0) * 1e3)
    secs = time.perf_counter() - t
    print(json.dumps({
        "framework": f"pytorch {torch.__version__}", "threads": a.threads, "input_side": a.side,
        "hidden": a.hidden, "batch": b, "iterations": a.iterations,
        "samples_per_second": b * a.iterations / secs, "ms_per_minibatch": secs * 1e3 / a.iterations,
        "median_ms": statistics.median(times), "min_ms": min(times),
    }))


if __name__ == "__main__":
    main()
