"""The `light` backbone in PyTorch, for the candle/PyTorch ratio in BENCHMARKS.md.

Same architecture as inference/src/light.rs (stem conv4x4/4 -> BN ReLU, conv3x3/2 -> BN ReLU,
two residual blocks, 1x1 head, bilinear x8). Run on 2 threads:
    python3 inference/benches/light_torch.py
"""
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(2)


def conv_bn(cin, cout, k, s, p):
    return nn.Sequential(nn.Conv2d(cin, cout, k, s, p), nn.BatchNorm2d(cout))


class Residual(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.a = conv_bn(c, c, 3, 1, 1)
        self.b = conv_bn(c, c, 3, 1, 1)

    def forward(self, x):
        return F.relu(self.b(F.relu(self.a(x))) + x)


class Light(nn.Module):
    def __init__(self, c1=16, c2=32, c3=32):
        super().__init__()
        self.stem = conv_bn(4, c1, 4, 4, 0)
        self.down = conv_bn(c1, c2, 3, 2, 1)
        self.block2 = Residual(c2)
        self.block3 = Residual(c2)
        self.head1 = conv_bn(c2, c3, 1, 1, 0)
        self.head2 = nn.Conv2d(c3, 1, 1)

    def forward(self, x):
        h, w = x.shape[2:]
        x = F.relu(self.stem(x))
        x = F.relu(self.down(x))
        x = self.block3(self.block2(x))
        q = self.head2(F.relu(self.head1(x)))
        return F.interpolate(q, size=(h, w), mode="bilinear", align_corners=False)


def timeit(f, n):
    f()
    best = float("inf")
    total = 0.0
    for _ in range(n):
        t = time.perf_counter()
        f()
        dt = time.perf_counter() - t
        best = min(best, dt)
        total += dt
    return total / n * 1e3, best * 1e3


net = Light()
print("parameters", sum(p.numel() for p in net.parameters()))
x16 = torch.randn(16, 4, 224, 224)
net.eval()
with torch.no_grad():
    mean, best = timeit(lambda: net(x16), 20)
print(f"infer_16_rotations_224: mean {mean:.1f} ms, best {best:.1f} ms")
net.train()
opt = torch.optim.SGD(net.parameters(), lr=1e-4, momentum=0.9, weight_decay=2e-5)
x1 = torch.randn(1, 4, 224, 224)


def step():
    opt.zero_grad()
    q = net(x1)[0, 0, 100, 115]
    loss = F.smooth_l1_loss(q, torch.tensor(1.0))
    loss.backward()
    opt.step()


mean, best = timeit(step, 20)
print(f"train_step_224: mean {mean:.1f} ms, best {best:.1f} ms")
