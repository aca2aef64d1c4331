#!/usr/bin/env python3
"""The same PilotNet variant as crates/policy (four convolutions, 484,091 parameters) in
PyTorch on the CPU, timed like `lanekeep bench policy`: training images/s at batch 50
(Adam, MSE + L2, dropout keep 0.8), inference latency at batch 1 and throughput at
batch 16. Medians over repeats. For a side-by-side ratio on one machine:

    python3 -m venv /tmp/torchvenv && /tmp/torchvenv/bin/pip install torch numpy
    /tmp/torchvenv/bin/python benches/pytorch_pilotnet.py --threads 2 --json
    cargo run --release -- bench policy --threads 2 --json

(PyPI's Linux torch wheel pulls several GB of CUDA libraries even for CPU use; keep it
in its own virtualenv, never in the project's dependencies.)
"""
import argparse
import json
import statistics
import time

import torch
import torch.nn as nn


class PilotNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.convs = nn.Sequential(
            nn.Conv2d(3, 24, 5, stride=2), nn.ELU(),
            nn.Conv2d(24, 36, 5, stride=2), nn.ELU(),
            nn.Conv2d(36, 48, 5, stride=2), nn.ELU(),
            nn.Conv2d(48, 64, 3, stride=1), nn.ELU(),
        )
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(64 * 3 * 20, 100), nn.ELU(), nn.Dropout(0.2),
            nn.Linear(100, 50), nn.ELU(), nn.Dropout(0.2),
            nn.Linear(50, 10), nn.ELU(), nn.Dropout(0.2),
            nn.Linear(10, 1),
        )

    def forward(self, x):
        return self.head(self.convs(x)).squeeze(1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--channels-last", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(20180423)
    net = PilotNet()
    params = sum(p.numel() for p in net.parameters())
    fmt = torch.channels_last if a.channels_last else torch.contiguous_format
    net = net.to(memory_format=fmt)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    x = torch.rand(50, 3, 66, 200).mul(2).sub(1).to(memory_format=fmt)
    y = torch.rand(50).sub(0.5)
    weights = [p for n, p in net.named_parameters() if n.endswith("weight")]

    def step():
        opt.zero_grad(set_to_none=True)
        loss = nn.functional.mse_loss(net(x), y) + 1e-4 / 2 * sum((w * w).sum() for w in weights)
        loss.backward()
        opt.step()

    net.train()
    for _ in range(3):
        step()
    rates = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        for _ in range(a.steps):
            step()
        rates.append(50 * a.steps / (time.perf_counter() - t0))
    net.eval()
    with torch.no_grad():
        one, sixteen = x[:1].contiguous(memory_format=fmt), x[:16].contiguous(memory_format=fmt)
        for _ in range(5):
            net(one)
        b1 = []
        for _ in range(a.repeat * 10):
            t0 = time.perf_counter()
            net(one)
            b1.append((time.perf_counter() - t0) * 1e3)
        b16 = []
        for _ in range(a.repeat * 3):
            t0 = time.perf_counter()
            net(sixteen)
            b16.append(16 / (time.perf_counter() - t0))
    report = {
        "framework": f"pytorch {torch.__version__}",
        "threads": a.threads,
        "parameters": params,
        "train_img_per_s": statistics.median(rates),
        "infer_b1_ms": statistics.median(b1),
        "infer_b16_img_per_s": statistics.median(b16),
    }
    if a.json:
        print(json.dumps(report, indent=2))
    else:
        for k, v in report.items():
            print(f"{k:22} {v}")


if __name__ == "__main__":
    main()
