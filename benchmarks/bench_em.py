"""Seconds per EM iteration at 10^5 and 10^6 labelled waypoints, against scikit-learn.

    python benchmarks/bench_em.py [--sizes 100000 1000000]

Each waypoint has three candidate activity instances (of random types), so an
iteration works on 3N pairs: one E-step and one M-step. The peer reference is
scikit-learn's GaussianMixture (3 components, 2-D, full covariances) on the
same number of points, timed over one iteration (``max_iter=1``, initialised
from random data points, which is cheap). Peak memory is the tracemalloc peak
(numpy reports its buffers) from building the training set through our
iterations, the data included. Timings on a shared 2-core
machine are noisy: read the ratio, measured in the same run. Both sides run
with ``--blas-threads`` BLAS threads (default 1): with two, a busy second core
makes OpenBLAS's threads wait on each other and either side can slow down
tenfold, which says nothing about the algorithms.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import tracemalloc
import warnings

import numpy as np

from planit.affordance.em import EMConfig, TrainingSet, assemble, e_step, m_step, random_params
from planit.affordance.features import pair_features
from planit.affordance.params import N_TYPES


def synthetic(n: int, rng: np.random.Generator) -> TrainingSet:
    """``n`` waypoints, each with three instances around it (pairs grouped by waypoint)."""
    m = 3
    points = np.repeat(rng.uniform(-3, 3, (n, 2)), m, axis=0)
    human = rng.uniform(-3, 3, (n * m, 2))
    angle = rng.uniform(-np.pi, np.pi, n * m)
    target = human + 2.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    types = rng.integers(0, N_TYPES, n * m)
    pairs = pair_features(points, human, target, angle, types)
    # Keep every pair explainable so each waypoint keeps its three instances.
    pairs = dataclasses.replace(pairs, dbar=np.clip(np.abs(pairs.dbar) % 1.0, 0.01, 0.99))
    counts = np.zeros((n, N_TYPES))
    np.add.at(counts, (np.repeat(np.arange(n), m), types), 1.0)
    return assemble(pairs, np.repeat(np.arange(n, dtype=np.int64), m), counts)


def ours(data: TrainingSet, repeats: int) -> tuple[float, float]:
    params = random_params(np.random.default_rng(1))
    config = EMConfig()
    resp, _ = e_step(data, params)
    best = float("inf")
    for _ in range(repeats):
        began = time.perf_counter()
        params, _ = m_step(data, resp, params, config)
        resp, _ = e_step(data, params)
        best = min(best, time.perf_counter() - began)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return best, peak / 2**30  # GiB


def peer(n: int, repeats: int) -> float:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    x = np.random.default_rng(2).normal(size=(n, 2))
    best = float("inf")
    for _ in range(repeats):
        gm = GaussianMixture(3, max_iter=1, init_params="random_from_data", random_state=0)
        began = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm.fit(x)
        best = min(best, time.perf_counter() - began)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--blas-threads", type=int, default=1)
    args = parser.parse_args()
    from threadpoolctl import threadpool_limits

    with threadpool_limits(args.blas_threads, user_api="blas"):
        run(args.sizes, args.repeats)


def run(sizes: list[int], repeats: int) -> None:
    """Print one line per size."""
    print(
        f"{'waypoints':>10} {'ours s/iter':>12} {'sklearn s/iter':>15} {'ratio':>6} {'peak GiB':>9}"
    )
    for n in sizes:
        tracemalloc.start()
        data = synthetic(n, np.random.default_rng(0))
        seconds, peak = ours(data, repeats)
        del data
        reference = peer(n, repeats)
        print(
            f"{n:>10} {seconds:>12.3f} {reference:>15.3f} {seconds / reference:>6.2f} {peak:>9.2f}"
        )


if __name__ == "__main__":
    main()
