"""Kernel forms with fewer FLOPs for the paper network's fc1 layer, timed against oneDNN's direct
convolution in the same run (issue 10: segmentation near the floor).

fc1 (12 x 12 kernel, dilation 4, 16 -> 120 channels) is 95.6 % of the network's FLOPs. Split
by the dilation into 16 undilated sub-grids (space to batch), it can run as

- ``fft``: FFT convolution per sub-grid (40 x 40 transforms), the product a complex batched
  matmul per frequency;
- ``winograd3`` / ``winograd6``: Winograd F(3x3, 3x3) / F(6x6, 3x3) on the kernel's 4 x 4
  blocks of 3 x 3 taps, the transformed product one grouped convolution (3.2x / 5.1x fewer
  multiplications than direct).

Each is checked against the direct layer (max |difference| of fc1's output) and timed (best
of ``--repeats``) on the canvases a 100 x 100 map's segmentation runs: axis headings 159 x 159,
diagonal 200 x 200, batch 1 and 4. Not part of ``python -m benchmarks``: it records why the
segmentation keeps the direct form (on the 2-core Xeon of session 10: FFT 1.3-2.2x slower;
Winograd F(3x3) 1.3-1.4x faster on one canvas, no faster on four; F(6x6) slower: their
transforms and gathers are memory-bound, and the small products run at half the matmul rate).

    python benchmarks/fc1_kernel_forms.py [--threads 2] [--repeats 5]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
import torch.nn.functional as F

from navstack.learning.models import build_model

try:
    from benchmarks.bench_segmentation import timed as best
except ImportError:  # run as a script from benchmarks/
    from bench_segmentation import timed as best


def winograd_matrices(m: int, points: tuple[float, ...]) -> tuple[np.ndarray, ...]:
    """A^T (m x a), G (a x 3), B^T (a x a) of F(m, 3), a = m + 2, the last point infinity."""
    r, a = 3, m + 2
    at, g = np.zeros((m, a)), np.zeros((a, r))
    for i, p in enumerate(points):
        at[:, i] = [p**k for k in range(m)]
        den = np.prod([p - q for j, q in enumerate(points) if j != i])
        g[i] = [p**k / den for k in range(r)]
    at[m - 1, a - 1] = g[a - 1, r - 1] = 1.0
    rows, rhs = [], []  # B^T solves sum_i At[k, i] G[i, s] Bt[i, t] = [t == k + s]
    for k in range(m):
        for s in range(r):
            for t in range(a):
                row = np.zeros((a, a))
                row[:, t] = at[k] * g[:, s]
                rows.append(row.ravel())
                rhs.append(float(t == k + s))
    bt = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0].reshape(a, a)
    return at, g, bt


class Winograd:
    """fc1 as Winograd F(m x m, 3 x 3) on the sub-grids (input tiles every 3 cells)."""

    def __init__(self, conv: torch.nn.Conv2d, m: int, points: tuple[float, ...]) -> None:
        at, g, bt = winograd_matrices(m, points)
        self.m, self.a, self.conv = m, m + 2, conv
        self.bt2 = torch.tensor(np.kron(bt, bt), dtype=torch.float32)
        self.at2 = torch.tensor(np.kron(at, at), dtype=torch.float32)
        w = conv.weight.detach().double()
        o, c, k, _ = w.shape
        blocks = w.reshape(o, c, k // 3, 3, k // 3, 3).permute(0, 1, 2, 4, 3, 5)
        gt = torch.tensor(g)
        u = torch.einsum("xi,ocabij,yj->xyocab", gt, blocks, gt)
        self.u = u.reshape(self.a * self.a * o, c, k // 3, k // 3).float().contiguous()

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        m, a, d, k, nb = self.m, self.a, 4, 12, 4
        step = m // 3
        b, c, h, w = x.shape
        ho, wo = (h - d * (k - 1) + d - 1) // d, (w - d * (k - 1) + d - 1) // d
        ti, tj = -(-ho // m), -(-wo // m)
        hp, wp = 3 * (step * (ti - 1) + nb - 1) + a, 3 * (step * (tj - 1) + nb - 1) + a
        x = F.pad(x, (0, max(0, wp * d - w), 0, max(0, hp * d - h)))[:, :, : hp * d, : wp * d]
        xs = x.reshape(b, c, hp, d, wp, d).permute(0, 3, 5, 1, 2, 4).reshape(b * 16, c, hp, wp)
        n = b * 16
        tiles = xs.unfold(2, a, 3).unfold(3, a, 3)
        big_i, big_j = tiles.shape[2], tiles.shape[3]
        v = (tiles.reshape(n, c, big_i, big_j, a * a) @ self.bt2.T).permute(0, 4, 1, 2, 3)
        mo = F.conv2d(v.reshape(n, a * a * c, big_i, big_j), self.u, stride=step, groups=a * a)
        o = self.conv.out_channels
        y = torch.matmul(self.at2, mo.reshape(n, a * a, -1)).reshape(b, d, d, m, m, o, ti, tj)
        y = y.permute(0, 5, 6, 3, 1, 7, 4, 2).reshape(b, o, ti * m * d, tj * m * d)
        return y[:, :, : h - d * (k - 1), : w - d * (k - 1)] + self.conv.bias[None, :, None, None]


class FFTConv:
    """fc1 as FFT convolutions of the 16 sub-grids (transform size ``size``)."""

    def __init__(self, conv: torch.nn.Conv2d, size: int = 40) -> None:
        self.conv, self.size, self._w = conv, size, {}

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        d, k, s = 4, 12, self.size
        b, c, h, w = x.shape
        hs, ws = -(-h // d), -(-w // d)
        if hs > s or ws > s:
            s = max(hs, ws)
        x = F.pad(x, (0, ws * d - w, 0, hs * d - h))
        xs = x.reshape(b, c, hs, d, ws, d).permute(0, 3, 5, 1, 2, 4).reshape(b * 16, c, hs, ws)
        if s not in self._w:
            wf = torch.fft.rfft2(self.conv.weight.detach().double(), s=(s, s)).conj()
            self._w[s] = wf.permute(2, 3, 1, 0).reshape(-1, c, wf.shape[0]).to(torch.complex64)
        xf = torch.fft.rfft2(xs, s=(s, s)).permute(2, 3, 0, 1).reshape(-1, b * 16, c)
        o = self.conv.out_channels
        yf = torch.bmm(xf, self._w[s]).reshape(s, s // 2 + 1, b * 16, o).permute(2, 3, 0, 1)
        y = torch.fft.irfft2(yf, s=(s, s))[:, :, : hs - k + 1, : ws - k + 1]
        y = y.reshape(b, d, d, o, hs - k + 1, ws - k + 1).permute(0, 3, 4, 1, 5, 2)
        y = y.reshape(b, o, (hs - k + 1) * d, (ws - k + 1) * d)
        return y[:, :, : h - d * (k - 1), : w - d * (k - 1)] + self.conv.bias[None, :, None, None]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    model = build_model("dilated_fcn_lenet", 60).eval()
    with torch.no_grad():
        for p in model.parameters():
            std = np.sqrt(2.0 / p[0].numel()) if p.dim() > 1 else 0.1
            p.copy_(torch.from_numpy(rng.normal(0.0, std, tuple(p.shape)).astype(np.float32)))
    forms = {
        "fft": FFTConv(model.fc1),
        "winograd3": Winograd(model.fc1, 3, (0, 1, -1, 2)),
        "winograd6": Winograd(model.fc1, 6, (0, 1, -1, 2, -2, 0.5, -0.5)),
    }
    print(f"torch {torch.__version__}, {args.threads} threads; fc1 ms (best of {args.repeats})")
    print("| canvas | direct | " + " | ".join(forms) + " |")
    print("|---|---:|" + "---:|" * len(forms))
    with torch.inference_mode():
        for b, size in ((1, 159), (4, 159), (1, 200), (4, 200)):
            x = torch.from_numpy(rng.integers(0, 2, (b, 1, size, size)).astype(np.float32))
            feat = F.relu(model.conv2(F.relu(model.conv1(x))))
            ref = model.fc1(feat)
            cells = [f"{1e3 * best(lambda f=feat: model.fc1(f), args.repeats):.1f}"]
            for fn in forms.values():
                err = float((fn(feat) - ref).abs().max())
                ms = 1e3 * best(lambda fn=fn, f=feat: fn(f), args.repeats)
                cells.append(f"{ms:.1f} (err {err:.0e})")
            print(f"| {b} x {size}^2 | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
