"""How near the machine's limit PPO's update runs on the fast path (frozen encoder), per minibatch.

One minibatch of the ``cpu`` preset's network (policy and critic trunks 529 -> 512 -> 512 with
SiLU, LSTMs 512 -> 128, ML-Agents' sizes: 32 sequences of 64 steps = batch 2048) forward, backward
and one Adam step, on stored 512-d features (the CNN does not run). Its floating-point work is
counted from the layer sizes and divided by the time; the baseline, measured in the same run, is
the machine's own dense float32 matrix product (``torch.mm`` of a 2048 x 512 by 512 x 512 matrix,
the trunk's shape). The last lines give each operator group's share (torch.profiler) and the
agent-steps per second that the update alone allows (``buffer / (epochs x minibatches x time)``).

Usage: ``.venv/bin/python bench/update.py [--threads 2] [--repeats 10]``
"""

from __future__ import annotations

import argparse
import os
import time

import torch
from torch.profiler import ProfilerActivity, profile

from acemsl.nn import ActorCritic, NetConfig

L, S, FEAT, VEC, H, LSTM = 64, 32, 512, 17, 512, 128  # sequence length, sequences, sizes of the cpu preset


def _time(fn, repeats: int) -> float:
    for _ in range(2):
        fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


def update_flops() -> float:
    """Multiply-adds x 2 of one minibatch, forward + backward (2x the forward), both trunks."""
    n = L * S
    mlp = n * ((FEAT + VEC) * H + H * H)
    lstm = n * (H + LSTM) * 4 * LSTM
    return 2 * 3 * 2 * (mlp + lstm)  # 2 flops per multiply-add, forward + backward, policy + critic


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--buffer", type=int, default=10240)
    ap.add_argument("--epochs", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    net = ActorCritic(NetConfig(image_size=64, vector_size=VEC, hidden_units=H, memory_size=2 * LSTM, shared_encoder=True))
    for p in net.pi_encoder.parameters():
        p.requires_grad_(False)
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], 3e-4)
    enc, vec = (torch.randn(L, S, FEAT), None), torch.randn(L, S, VEC)
    state = tuple(torch.zeros(S, LSTM) for _ in range(4))

    def minibatch():
        mu, _, v, _ = net(None, vec, state, encoded=enc)
        loss = mu.square().mean() + v.square().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    a, b = torch.randn(L * S, H), torch.randn(H, H)
    t_mm = _time(lambda: torch.mm(a, b), 5 * args.repeats)
    peak = 2 * L * S * H * H / t_mm
    t_mb = _time(minibatch, args.repeats)
    achieved = update_flops() / t_mb
    per_update = args.buffer // (L * S)
    print(f"# bench/update.py: {args.threads} torch threads, torch {torch.__version__}, {os.cpu_count()} CPUs")
    print(f"{'what':>34} {'ms':>8} {'GFLOP/s':>9}")
    print(f"{'baseline: torch.mm 2048x512x512':>34} {t_mm * 1e3:8.2f} {peak / 1e9:9.1f}")
    print(f"{'PPO minibatch (fwd+bwd+Adam)':>34} {t_mb * 1e3:8.1f} {achieved / 1e9:9.1f}")
    print(f"update at {100 * achieved / peak:.0f} % of the machine's matrix-product rate")
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            minibatch()
    groups = {"LSTM": 0.0, "dense (mm, addmm)": 0.0, "other": 0.0}
    for ev in prof.key_averages():
        key = "LSTM" if "rnn" in ev.key else "dense (mm, addmm)" if ev.key in ("aten::mm", "aten::addmm") else "other"
        groups[key] += ev.self_cpu_time_total
    total = sum(groups.values())
    print("shares: " + ", ".join(f"{k} {100 * v / total:.0f} %" for k, v in groups.items()))
    t_update = args.epochs * per_update * t_mb
    print(f"update alone: {t_update:.2f} s per {args.buffer} agent steps ({args.epochs} epochs x {per_update} "
          f"minibatches): at most {args.buffer / t_update:,.0f} agent-steps/s for the whole loop")


if __name__ == "__main__":
    main()
