#!/usr/bin/env python3
"""PyTorch reference timings for PanosterS, to race `panoster bench salsanext` against.

    $VENV/bin/python scripts/salsanext_torch_bench.py --threads 2 --repeat 5 [--only conv|forward|step]

Measures (CPU, float32, batch 1, channels NCHW as PyTorch prefers):
  - conv2d forward + backward (input, weight, bias gradients) at the same SalsaNext layer sizes as
    `conv2d-salsanext` (src/bench/salsanext.rs);
  - PanosterS inference forward (eval mode, no_grad) at 64 x 2048;
  - a PanosterS training step at 64 x 2048: forward in train mode, weighted cross-entropy on the
    semantic logits plus a cross-entropy on the instance logits as a stand-in for the clustering losses
    (the Rust step computes Lovasz, impurity and fragmentation too, so PyTorch's step does less work),
    backward, SGD momentum 0.9 update.
The network is SalsaNext as published (Cortinhal et al. 2020), written out here, with Panoster's second
decoder and instance head; its semantic-only form has 6,711,572 parameters (checked at start-up).
Prints one JSON object per measurement: op, case, median_s, peak_rss_mib.
"""
import argparse
import json
import resource
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class ResContextBlock(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 1)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv3 = nn.Conv2d(cout, cout, 3, dilation=2, padding=2)
        self.bn2 = nn.BatchNorm2d(cout)

    def forward(self, x):
        s = F.leaky_relu(self.conv1(x))
        a = self.bn1(F.leaky_relu(self.conv2(s)))
        a = self.bn2(F.leaky_relu(self.conv3(a)))
        return s + a


class ResBlock(nn.Module):
    def __init__(self, cin, cout, pooling=True, drop_out=True):
        super().__init__()
        self.pooling, self.drop_out = pooling, drop_out
        self.conv1 = nn.Conv2d(cin, cout, 1)
        self.conv2 = nn.Conv2d(cin, cout, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv3 = nn.Conv2d(cout, cout, 3, dilation=2, padding=2)
        self.bn2 = nn.BatchNorm2d(cout)
        self.conv4 = nn.Conv2d(cout, cout, 2, dilation=2, padding=1)
        self.bn3 = nn.BatchNorm2d(cout)
        self.conv5 = nn.Conv2d(cout * 3, cout, 1)
        self.bn4 = nn.BatchNorm2d(cout)
        self.dropout = nn.Dropout2d(p=0.2)
        self.pool = nn.AvgPool2d(3, stride=2, padding=1)

    def forward(self, x):
        s = F.leaky_relu(self.conv1(x))
        a1 = self.bn1(F.leaky_relu(self.conv2(x)))
        a2 = self.bn2(F.leaky_relu(self.conv3(a1)))
        a3 = self.bn3(F.leaky_relu(self.conv4(a2)))
        a = s + self.bn4(F.leaky_relu(self.conv5(torch.cat((a1, a2, a3), dim=1))))
        b = self.dropout(a) if self.drop_out else a
        if self.pooling:
            return self.pool(b), a
        return b


class UpBlock(nn.Module):
    def __init__(self, cin, cout, drop_out=True):
        super().__init__()
        self.drop_out = drop_out
        self.d1, self.d2, self.d3 = nn.Dropout2d(0.2), nn.Dropout2d(0.2), nn.Dropout2d(0.2)
        self.conv1 = nn.Conv2d(cin // 4 + 2 * cout, cout, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, dilation=2, padding=2)
        self.bn2 = nn.BatchNorm2d(cout)
        self.conv3 = nn.Conv2d(cout, cout, 2, dilation=2, padding=1)
        self.bn3 = nn.BatchNorm2d(cout)
        self.conv4 = nn.Conv2d(cout * 3, cout, 1)
        self.bn4 = nn.BatchNorm2d(cout)

    def forward(self, x, skip):
        up = nn.functional.pixel_shuffle(x, 2)
        if self.drop_out:
            up = self.d1(up)
        b = torch.cat((up, skip), dim=1)
        if self.drop_out:
            b = self.d2(b)
        e1 = self.bn1(F.leaky_relu(self.conv1(b)))
        e2 = self.bn2(F.leaky_relu(self.conv2(e1)))
        e3 = self.bn3(F.leaky_relu(self.conv3(e2)))
        e = self.bn4(F.leaky_relu(self.conv4(torch.cat((e1, e2, e3), dim=1))))
        return self.d3(e) if self.drop_out else e


class Decoder(nn.Module):
    def __init__(self, b):
        super().__init__()
        self.up = nn.ModuleList([UpBlock(8 * b, 4 * b), UpBlock(4 * b, 4 * b), UpBlock(4 * b, 2 * b), UpBlock(2 * b, b, drop_out=False)])

    def forward(self, x, skips):
        for blk, s in zip(self.up, reversed(skips)):
            x = blk(x, s)
        return x


class PanosterS(nn.Module):
    def __init__(self, classes=19, clusters=60, b=32, panoptic=True):
        super().__init__()
        self.context = nn.ModuleList([ResContextBlock(5, b), ResContextBlock(b, b), ResContextBlock(b, b)])
        self.res = nn.ModuleList([
            ResBlock(b, 2 * b, drop_out=False), ResBlock(2 * b, 4 * b), ResBlock(4 * b, 8 * b),
            ResBlock(8 * b, 8 * b), ResBlock(8 * b, 8 * b, pooling=False)])
        self.sem_decoder = Decoder(b)
        self.sem_head = nn.Conv2d(b, classes, 1)
        self.panoptic = panoptic
        if panoptic:
            self.inst_decoder = Decoder(b)
            self.inst_head = nn.Conv2d(2 * b, clusters, 1)

    def forward(self, x):
        for blk in self.context:
            x = blk(x)
        skips = []
        for blk in self.res[:-1]:
            x, s = blk(x)
            skips.append(s)
        x = self.res[-1](x)
        sem = self.sem_decoder(x, skips)
        sem_logits = self.sem_head(sem)
        if not self.panoptic:
            return sem_logits, None
        inst = self.inst_decoder(x, skips)
        return sem_logits, self.inst_head(torch.cat((sem.detach(), inst), dim=1))


CONV_CASES = [
    ("context 3x3 32->32 @64x2048", 64, 2048, 32, 32, 3, 1, 1),
    ("res1 dilated 3x3 64->64 @64x2048", 64, 2048, 64, 64, 3, 2, 2),
    ("res1 dilated 2x2 64->64 @64x2048", 64, 2048, 64, 64, 2, 1, 2),
    ("up4 3x3 80->32 @64x2048", 64, 2048, 80, 32, 3, 1, 1),
    ("res3 3x3 128->256 @16x512", 16, 512, 128, 256, 3, 1, 1),
    ("res5 dilated 3x3 256->256 @4x128", 4, 128, 256, 256, 3, 2, 2),
]


def timed(fn, repeat, warmup):
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def rss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--only", choices=["conv", "forward", "step"])
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    n = sum(p.numel() for p in PanosterS(classes=20, panoptic=False).parameters())
    assert n == 6_711_572, n
    if a.only in (None, "conv"):
        for name, h, w, cin, cout, k, pad, dil in CONV_CASES:
            conv = nn.Conv2d(cin, cout, k, padding=pad, dilation=dil)
            x = torch.randn(1, cin, h, w, requires_grad=True)

            def run():
                conv.zero_grad(set_to_none=True)
                x.grad = None
                conv(x).sum().backward()

            print(json.dumps({"op": "conv2d-salsanext", "case": name, "median_s": timed(run, a.repeat, a.warmup), "threads": a.threads}), flush=True)
    net = PanosterS()
    x = torch.randn(1, 5, 64, 2048)
    if a.only in (None, "forward"):
        net.eval()

        def fwd():
            with torch.no_grad():
                net(x)

        print(json.dumps({"op": "forward-salsanext", "median_s": timed(fwd, a.repeat, a.warmup), "peak_rss_mib": rss_mib(), "threads": a.threads}), flush=True)
    if a.only in (None, "step"):
        net.train()
        opt = torch.optim.SGD(net.parameters(), lr=1e-3, momentum=0.9, weight_decay=1e-4)
        sem_t = torch.randint(0, 19, (1, 64, 2048))
        inst_t = torch.randint(0, 60, (1, 64, 2048))
        weights = torch.ones(19)

        def step():
            opt.zero_grad(set_to_none=True)
            s, i = net(x)
            loss = F.cross_entropy(s, sem_t, weight=weights) + F.cross_entropy(i, inst_t)
            loss.backward()
            opt.step()

        print(json.dumps({"op": "train-step-salsanext", "median_s": timed(step, a.repeat, a.warmup), "peak_rss_mib": rss_mib(), "threads": a.threads, "parameters": sum(p.numel() for p in net.parameters())}), flush=True)


if __name__ == "__main__":
    main()
