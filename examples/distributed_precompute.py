#!/usr/bin/env python3
"""The visibility precomputation of a scene on a local Dask cluster, timed
for each number of worker processes (one thread each), with a check that
every run wrote the same bytes.

    pip install ".[distributed]"          # in the repository root
    python examples/distributed_precompute.py scenes/blocker.toml --workers 1,2

Options: --workers 1,2 (worker processes of each run), --resolution R (16),
--sh-orders 4,8 (none), -o DIR (out/distributed: the caches, one per run).
On a real cluster, pass its `Client` to `polylight.distributed.precompute`
instead (README § Precomputation on a cluster, docs/cluster.md).
"""

import argparse
import logging
import time
from pathlib import Path

import polylight
import polylight.distributed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", type=Path)
    ap.add_argument("--workers", default="1,2", help="worker processes of each run, e.g. 1,2")
    ap.add_argument("--resolution", type=int, default=16)
    ap.add_argument("--sh-orders", default="", help="SH visibility orders, e.g. 4,8")
    ap.add_argument("-o", "--out", type=Path, default=Path("out/distributed"))
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    sh_orders = [int(n) for n in args.sh_orders.split(",") if n]
    args.out.mkdir(parents=True, exist_ok=True)
    scene = polylight.Scene.load(args.scene)
    print(f"{args.scene}: {scene.num_vertices} vertices, R = {args.resolution}")
    caches = []
    for workers in [int(w) for w in args.workers.split(",")]:
        with LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
        ) as cluster, Client(cluster) as client:
            cache = args.out / f"{args.scene.stem}.{workers}.bspvt"
            t = time.perf_counter()
            r = polylight.distributed.precompute(
                scene, client, resolution=args.resolution, sh_orders=sh_orders, progress=False, output=cache
            )
            print(f"{workers} worker(s): {r['shards']} shards, {time.perf_counter() - t:.2f} s → {cache}")
            caches.append(cache)
    same = len({c.read_bytes() for c in caches}) == 1
    print("caches byte-identical" if same else "caches DIFFER")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
