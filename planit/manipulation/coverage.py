"""Where the paths went: importance weights that correct the bad waypoints for coverage.

EM (:mod:`planit.manipulation.em`) fits each pair's Ψ to the features of the
bad-labelled waypoints. Those are distributed like the cost *times where the
paths went*: the expected number of bad rows of pair a with features f
(r, h̄, x) is about n_a(f) · P(bad | f), n_a(f) the density of *all* labelled
waypoints' rows of pair a in feature space (the coverage). Weighting each bad
row by 1 / n_a(f) makes the weighted rows of pair a distributed like
P(bad | f) (up to a constant), so the M-step's Gaussian, Beta and von Mises
fit the cost per unit of coverage rather than the coverage itself.

n_a is a kernel density estimate over every row of every labelled waypoint
(bad, neutral or good) against the instances of pair a, scaled to a count
(the number of coverage rows times the KDE), so weights of different pairs are
comparable and η still reads the relative mass of each pair's cost. Kernel: a
product of Gaussians on r and (human pairs) h̄ and on the two components of x;
on the unit circle the latter is a von Mises kernel in the angle with
κ = 1 / h_x². Bandwidths: Scott's rule per column, h = sd · n^(-1/(d+4)), the
two x columns sharing the root of their mean variance (the documented default
of :func:`scipy.stats.gaussian_kde`, per axis). No clipping is needed: every
bad waypoint is also a labelled waypoint, so its own kernel is in n_a and bounds
its weight.

The coverage counts the distance's volume growth too (more space lies at large
r), so with these weights Ψ's distance term is the note's N(r): the volume term
(``EMConfig.volume``) would count it twice. The weights are scaled to mean 1
over the bad rows, so the prior's pseudo-waypoints keep their weight.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import logsumexp

from planit.affordance.densities import FloatArray
from planit.manipulation.em import TrainingSet
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS

#: Rows of the coverage sample handled at once by the KDE (memory: chunk x sample floats).
KDE_CHUNK = 512
#: A bandwidth never falls below this (a column that is constant, e.g. one target).
MIN_BANDWIDTH = 1e-3


def pair_columns(data: TrainingSet, rows: np.ndarray, human: bool) -> FloatArray:
    """The feature columns of ``rows`` (n,) for the KDE: r, (h̄,) x0, x1; (n, 3) or (n, 4)."""
    cols = (
        [data.r[rows]] + ([data.hbar[rows]] if human else []) + [data.x[rows, 0], data.x[rows, 1]]
    )
    return np.stack(cols, axis=1)


def scott_bandwidths(sample: FloatArray) -> FloatArray:
    """Scott's rule per column of ``sample`` (n, d), the last two (x) sharing one, (d,).

    The dimension in the rule is the feature space's: d - 1 (x is an angle)."""
    n, d = sample.shape
    factor = n ** (-1.0 / ((d - 1) + 4))
    sd = sample.std(axis=0, ddof=1) if n > 1 else np.ones(d)
    sd[-2:] = math.sqrt(float(np.mean(sd[-2:] ** 2)))
    return np.asarray(np.maximum(sd * factor, MIN_BANDWIDTH), dtype=float)


def log_kde(points: FloatArray, sample: FloatArray, bandwidth: FloatArray) -> FloatArray:
    """log of the product-Gaussian kernel density of ``sample`` (n, d) at ``points`` (m, d),
    bandwidths (d,), as a density over the d columns; (m,)."""
    z_sample = sample / bandwidth
    log_norm = (
        -math.log(len(sample))
        - float(np.log(bandwidth).sum())
        - 0.5 * len(bandwidth) * math.log(2 * math.pi)
    )
    out = np.empty(len(points))
    for lo in range(0, len(points), KDE_CHUNK):
        z = points[lo : lo + KDE_CHUNK] / bandwidth
        sq = (z**2).sum(axis=1)[:, None] - 2.0 * z @ z_sample.T + (z_sample**2).sum(axis=1)[None, :]
        out[lo : lo + KDE_CHUNK] = logsumexp(-0.5 * np.maximum(sq, 0.0), axis=1)
    return np.asarray(out + log_norm, dtype=float)


def coverage_weights(bad: TrainingSet, cover: TrainingSet) -> FloatArray:
    """Weights (R,) of ``bad``'s rows: 1 / n_pair(features), n the coverage rows' count density
    of the row's pair (module docstring), scaled to mean 1 over the rows. ``cover`` holds every
    labelled waypoint (the bad ones among them); ValueError if a bad row's pair has no row there."""
    log_w = np.zeros(len(bad.r))
    for a in range(N_PAIRS):
        rows = np.flatnonzero(bad.pair == a)
        if len(rows) == 0:
            continue
        ref = np.flatnonzero(cover.pair == a)
        if len(ref) == 0:
            raise ValueError(f"pair {a} has bad rows but no coverage rows")
        human = bool(HUMAN_PAIR[a])
        sample = pair_columns(cover, ref, human)
        bw = scott_bandwidths(sample)
        log_density = log_kde(pair_columns(bad, rows, human), sample, bw)
        log_w[rows] = -(math.log(len(ref)) + log_density)
    w = np.exp(log_w - log_w.max())
    return np.asarray(w / w.mean(), dtype=float)
