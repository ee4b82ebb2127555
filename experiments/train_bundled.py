"""Train the bundled model: the paper's settings on (a seeded subset of) the training split.

    python experiments/train_bundled.py --data DATA_DIR --examples 100000 --out MODEL_DIR

DATA_DIR comes from ``navstack collect --split train --out DATA_DIR --examples 200000``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from navstack.learning.dataset import load_dataset
from navstack.learning.training import TrainParams, train_to_directory


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--examples", type=int, default=0, help="seeded subset size (0 = all)")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-bf16", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ds = load_dataset(args.data)
    if args.examples and args.examples < len(ds):
        idx = np.sort(np.random.default_rng(args.seed).permutation(len(ds))[: args.examples])
        ds = ds.subset(idx)
    params = TrainParams(epochs=args.epochs, seed=args.seed, bf16=not args.no_bf16)
    t0 = time.time()
    train_to_directory(
        ds,
        args.out,
        params=params,
        progress=False,
        extra={"train_data": str(args.data), "train_subset_seed": args.seed},
    )
    print(f"trained on {len(ds)} examples in {time.time() - t0:.0f} s -> {args.out}")


if __name__ == "__main__":
    main()
