"""A plain implementation of the paper's segmentation, as a whole process: bench_cli's baseline.

What the paper describes, written the obvious way: load the map and the paper's network, pad
the map by half the receptive field with UNKNOWN, and for each of 8 headings rotate the padded
map (nearest neighbour, ``scipy.ndimage.rotate``), run the fully convolutional network over all
of it, rotate its output back and keep the per-cell maximum; write the scores as ``OUT.npy``.
No cache, no banding, no lattice sharing, the network in float32 with torch. It agrees with
navstack's segmentation of the paper's network at the right-angle headings (mean absolute
difference 0.0007) and differs by its own resampling at the diagonal ones.

    python benchmarks/plain_segment.py MAP.yaml OUT.npy [--model CHECKPOINT]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def segment_plain(trinary, model, orientations: int = 8):
    """(rows, cols) float32 max over ``orientations`` headings of the network's collision
    probability, NaN where the map is unknown."""
    import numpy as np
    import scipy.ndimage as ndi
    import torch

    unknown = np.isnan(trinary) | (trinary == 0.5)
    # the networks read the map x-major (input [u, v] is the cell at x = u, y = v) and a
    # heading turns the map the other way
    t = np.where(np.isnan(trinary), 0.5, trinary).astype(np.float32).T
    n = model.input_size
    c = n // 2
    padded = np.pad(t, ((c, n - c - 1), (c, n - c - 1)), constant_values=0.5)
    best = np.zeros(t.shape, np.float32)
    for k in range(orientations):
        angle = 360.0 * k / orientations
        rot = ndi.rotate(padded, -angle, order=0, reshape=True, cval=0.5)
        with torch.no_grad():
            logits = model(torch.from_numpy(np.ascontiguousarray(rot))[None, None])
        p = torch.softmax(logits, dim=1)[0, 1].numpy()
        full = np.zeros(rot.shape, np.float32)
        full[c : c + p.shape[0], c : c + p.shape[1]] = p  # output [u, v] is pose [u + c, v + c]
        back = ndi.rotate(full, angle, order=0, reshape=True, cval=0.0)
        r0 = (back.shape[0] - padded.shape[0]) // 2
        c0 = (back.shape[1] - padded.shape[1]) // 2
        crop = back[r0 + c : r0 + c + t.shape[0], c0 + c : c0 + c + t.shape[1]]
        np.maximum(best, crop, out=best)
    best = best.T
    best[unknown] = np.nan
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("out")
    ap.add_argument("--model", default=None, help="checkpoint (default: the paper's network)")
    args = ap.parse_args(argv)
    import numpy as np

    from navstack.learning import PAPER_MODEL
    from navstack.learning.checkpoint import load_checkpoint
    from navstack.mapio import load_map

    model, _ = load_checkpoint(args.model or PAPER_MODEL)
    np.save(args.out, segment_plain(load_map(args.map).trinary(), model))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
