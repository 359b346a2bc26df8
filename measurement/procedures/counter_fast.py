"""Fast path of the phase counter: the count's exact first two moments (derived, not tabulated) and its draws.

Equation (1) (the count C) and the notation are those of :mod:`.phase_counter`.

With u₀ uniform, E[C] = Mδ exactly (φ̂ unbiased). Expanding the sawtooth ⌈x⌉ − x in its Fourier series and
averaging over u₀ and the Gaussian ε gives the exact variance of (1) under the first-order jitter model:

    var C = σ_ε² Σ_kl r_kl + Σ_kl [ b(Δ_kl, 2σ_ε²(1 − r_kl)) + b(Δ_kl, 0) − b(Δ_kl + δ, σ_ε²) − b(Δ_kl − δ, σ_ε²) ]  (2)

with Δ_kl = frac((k − l) h), r_kl = r((k − l) T/2) and the Gaussian-smoothed periodic Bernoulli polynomial

    b(x, D) = Σ_{n≥1} cos(2πnx) e^{−2π²n²D} / (2π²n²) = ½ E[B₂({x + √D Z})],  B₂(y) = y² − y + 1/6.

For the stratified vernier the last three terms are exactly 1/12 − 2 b(Mδ, M²σ_ε²). The first term is the noise;
the rest is quantisation (w(1 − w) at σ_ε → 0, → M/12 + 1/12 for σ_ε ≫ 1). The fast path draws

    C = ⌈Mδ + X + v⌉ − 1,   X ~ N(0, V_X),   v ~ U[0, 1),                                               (3)

an integer lattice variable with the exact mean and, choosing V_X by var(3) = V_X + 1/6 − 2 b(Mδ, V_X) = (2), the
exact variance; (3) is exact without noise and the lattice-Gaussian limit of (1) for many edges. The tests compare
it with the waveform path by two-sample KS, Anderson–Darling, Levene and Welch tests from σ_ε = 0.003 tick (1.5 m,
low noise: a 2–3-valued count) to 4.4 ticks (25 m, high noise), and drop-in variants (no quantisation term, or a
variance 30 % high) are rejected there. Cost: O(1) per draw after O(1) per link (the σ-only part of (2) is a cached
cubic spline in log σ, accurate to 10⁻⁵).
"""

from __future__ import annotations

import hashlib
import math
from functools import lru_cache
from importlib import resources

import numpy as np
from scipy.special import ndtr

from ..spline import CubicSpline
from .counter_design import PhaseCounterDesign

__all__ = ["QUANTISATION_LOG_SIGMA", "TABLE_PACKAGE", "count_variance", "format_quantisation_table",
           "lattice_variance", "phase_from_count", "quantisation_table_name", "quantisation_values",
           "read_quantisation_table", "sample_counts_fast", "smoothed_bernoulli", "solve_lattice_variance"]

QUANTISATION_LOG_SIGMA = (-10.0, 7.0, 1701)
"""Knots of the G(σ) table: ``np.linspace(*QUANTISATION_LOG_SIGMA)`` in log₁₀ σ [ticks] (100 per decade)."""

TABLE_PACKAGE = ("measurement", "data")
"""(package, folder) of the shipped quantisation tables (``tools/make_counter_tables.py`` writes them)."""

_FOURIER_MIN_D = 0.05
"""b(x, D) switches from the image sum to its Fourier series above this D (12 harmonics then exact to 1e-60)."""


def smoothed_bernoulli(x, D) -> np.ndarray:
    """b(x, D) = Σ_{n≥1} cos(2πnx) e^{−2π²n²D} / (2π²n²) = ½ E[B₂({x + √D Z})], Z ~ N(0, 1).

    B₂(y) = y² − y + 1/6 is the second Bernoulli polynomial; b(x, 0) = B₂({x})/2 (b(0, 0) = 1/12). Evaluated by
    the Fourier series for D > 0.05 and by summing truncated-Gaussian moments over the periodic images otherwise,
    both exact to rounding.

    Parameters
    ----------
    x : array_like [ticks]
        Phase offset (any real; only its fractional part matters).
    D : array_like [ticks²]
        Gaussian smoothing variance, ≥ 0; broadcasts with ``x``.

    Returns
    -------
    ndarray, broadcast shape of ``x`` and ``D``.
    """
    x, D = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(D, dtype=float))
    out = np.empty(x.shape)
    big = D > _FOURIER_MIN_D
    if big.any():
        n = np.arange(1, 13, dtype=float)
        xb, Db = x[big][..., None], D[big][..., None]
        out[big] = np.sum(np.cos(2 * np.pi * n * xb) * np.exp(-2 * np.pi**2 * n**2 * Db) / (2 * np.pi**2 * n**2),
                          axis=-1)
    small = ~big
    if small.any():
        xs = np.mod(x[small], 1.0)
        s = np.sqrt(D[small])
        val = 0.5 * (xs**2 - xs + 1.0 / 6.0)
        pos = s > 0
        if pos.any():
            m = xs[pos][:, None] - np.arange(-3, 4)[None, :]          # mean of Y − j, Y ~ N(x, s²)
            sp = s[pos][:, None]
            a, c = -m / sp, (1.0 - m) / sp
            pa, pc = np.exp(-0.5 * a**2) / math.sqrt(2 * math.pi), np.exp(-0.5 * c**2) / math.sqrt(2 * math.pi)
            prob = ndtr(c) - ndtr(a)
            e1 = m * prob + sp * (pa - pc)                                 # E[(Y − j) 1{j ≤ Y < j+1}]
            e2 = (m**2 + sp**2) * prob + 2 * m * sp * (pa - pc) + sp**2 * (a * pa - c * pc)
            val[pos] = 0.5 * np.sum(e2 - e1 + prob / 6.0, axis=-1)
        out[small] = val
    return out


def quantisation_values(design: PhaseCounterDesign) -> tuple[np.ndarray, np.ndarray, float]:
    """The exact σ-only quantisation term on its knots: (log₁₀ σ (1701,), G(σ) = Σ_kl b(Δ_kl, 2σ²(1 − r_kl)) (1701,),
    S0 = Σ_kl b(Δ_kl, 0) = G(0)) (module docstring, eq. 2). About 0.1-0.2 s: shipped precomputed as package data
    for the presets' designs (:func:`read_quantisation_table`)."""
    L, mult, r = design.lag_table()
    delta = design.edge_clock_phases(L)
    log_sigma = np.linspace(*QUANTISATION_LOG_SIGMA)
    sigma2 = 10.0 ** (2 * log_sigma)
    G = np.sum(mult * smoothed_bernoulli(delta[None, :], 2 * sigma2[:, None] * (1 - r[None, :])), axis=1)
    S0 = float(np.sum(mult * smoothed_bernoulli(delta, 0.0)))
    return log_sigma, G, S0


def quantisation_table_name(design: PhaseCounterDesign) -> str:
    """File name of ``design``'s table: a SHA-256 digest of everything G depends on (the pair multiplicities, the
    edges' clock phases Δ_L, the noise correlations r_L, the knots), so a table is used only for its own design."""
    L, mult, r = design.lag_table()
    h = hashlib.sha256()
    for a in (mult, design.edge_clock_phases(L), r, np.linspace(*QUANTISATION_LOG_SIGMA)):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    return f"counter_quantisation_{h.hexdigest()[:16]}.csv"


def format_quantisation_table(design: PhaseCounterDesign, G, S0: float) -> str:
    """CSV text of a table: comment lines (design, S0), then ``log10_sigma,G`` with round-trip (repr) floats, so
    reading it back gives the computed values bit for bit."""
    lines = ["# G(sigma) = sum_kl b(Delta_kl, 2 sigma^2 (1 - r_kl)) of measurement/procedures/counter_fast.py eq. (2)",
             "# written by tools/make_counter_tables.py; do not edit",
             f"# design: {design!r}",
             f"# S0 = {float(S0)!r}",
             "log10_sigma,G"]
    lines += [f"{float(x)!r},{float(g)!r}" for x, g in zip(np.linspace(*QUANTISATION_LOG_SIGMA), G)]
    return "\n".join(lines) + "\n"


def read_quantisation_table(design: PhaseCounterDesign) -> tuple[np.ndarray, float] | None:
    """(G on the knots, S0) from the shipped table of ``design``, or None if none is shipped."""
    res = resources.files(TABLE_PACKAGE[0]).joinpath(TABLE_PACKAGE[1], quantisation_table_name(design))
    try:
        text = res.read_text()
    except (FileNotFoundError, NotADirectoryError):
        return None
    S0 = None
    G = []
    for line in text.splitlines():
        if line.startswith("# S0 = "):
            S0 = float(line[7:])
        elif line and not line.startswith(("#", "log10_sigma")):
            G.append(float(line.split(",")[1]))
    if S0 is None or len(G) != QUANTISATION_LOG_SIGMA[2]:
        return None
    return np.array(G), S0


@lru_cache(maxsize=32)
def _quantisation_table(design: PhaseCounterDesign):
    """Cubic spline in log₁₀ σ of G(σ) (:func:`quantisation_values`; 100 knots per decade, 1e-10 … 1e7 ticks),
    and S0 = G(0): read from the shipped table where there is one, else computed."""
    shipped = read_quantisation_table(design)
    if shipped is None:
        _, G, S0 = quantisation_values(design)
    else:
        G, S0 = shipped
    return CubicSpline(np.linspace(*QUANTISATION_LOG_SIGMA), G), S0


def _g_term(design: PhaseCounterDesign, sigma) -> np.ndarray:
    """G(σ) from the cached spline; linear in σ between G(0) and the first knot (G − G(0) ∝ σ there)."""
    spline, G0 = _quantisation_table(design)
    sigma = np.asarray(sigma, dtype=float)
    lo = 1e-10
    with np.errstate(divide="ignore"):
        ls = np.clip(np.log10(np.maximum(sigma, lo)), -10.0, 7.0)
    inner = spline(ls)
    tiny = G0 + (spline(-10.0) - G0) * sigma / lo
    return np.where(sigma < lo, tiny, inner)


def _h_term(design: PhaseCounterDesign, sigma, delta) -> np.ndarray:
    """Σ_kl [b(Δ_kl + δ, σ²) + b(Δ_kl − δ, σ²)]."""
    sigma, delta = np.broadcast_arrays(np.asarray(sigma, dtype=float), np.asarray(delta, dtype=float))
    M = design.n_edges
    if design.stratified:
        return 2.0 * smoothed_bernoulli(M * delta, (M * sigma) ** 2)
    L, mult, _ = design.lag_table()
    dl = design.edge_clock_phases(L)
    s2 = (sigma**2)[..., None]
    # pairs at lags ±L: b is even, so b(−Δ_L ± δ) = b(Δ_L ∓ δ) and both lags give b(Δ_L + δ) + b(Δ_L − δ)
    d = delta[..., None]
    return np.sum(mult * (smoothed_bernoulli(dl + d, s2) + smoothed_bernoulli(dl - d, s2)), axis=-1)


def count_variance(design: PhaseCounterDesign, sigma, delta, exact_g: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Exact variance of the count C of eq. (1) over u₀ and the Gaussian edge jitter (eq. 2 of the module).

    Parameters
    ----------
    design : PhaseCounterDesign
    sigma : array_like [ticks]
        σ_ε, edge timing jitter.
    delta : array_like [ticks]
        δ = |φ| R / 2π, lag of each received edge behind its reference edge.
    exact_g : bool
        Evaluate the σ-only term directly instead of interpolating its cached table (tests).

    Returns
    -------
    (var_count, var_noise) : tuple of ndarray [ticks²]
        var C, and its noise part σ_ε² Σ_kl r_kl (the rest is quantisation).
    """
    sigma, delta = np.broadcast_arrays(np.asarray(sigma, dtype=float), np.asarray(delta, dtype=float))
    var_noise = sigma**2 * design.noise_sum
    _, S0 = _quantisation_table(design)
    if exact_g:
        L, mult, r = design.lag_table()
        dl = design.edge_clock_phases(L)
        G = np.sum(mult * smoothed_bernoulli(dl, 2 * (sigma**2)[..., None] * (1 - r)), axis=-1)
    else:
        G = _g_term(design, sigma)
    return var_noise + G + S0 - _h_term(design, sigma, delta), var_noise


def lattice_variance(mu, V) -> np.ndarray:
    """var(⌈μ + X + v⌉) = V + 1/6 − 2 b(μ, V) for X ~ N(0, V), v ~ U[0, 1) (the fast draw (3))."""
    return np.asarray(V, dtype=float) + 1.0 / 6.0 - 2.0 * smoothed_bernoulli(mu, V)


def solve_lattice_variance(mu, var_count, iterations: int = 48) -> np.ndarray:
    """V_X ≥ 0 with :func:`lattice_variance` (μ, V_X) = ``var_count`` (monotone in V_X: its slope is the
    wrapped-normal density at μ), by bisection on [var − ¼, var]."""
    mu, target = np.broadcast_arrays(np.asarray(mu, dtype=float), np.asarray(var_count, dtype=float))
    shape = mu.shape
    mu, target = mu.ravel(), target.ravel()
    V = np.maximum(target - 1.0 / 6.0, 0.0)
    # for V ≥ 1.3 the lattice term 2 b(μ, V) is below 1e-12: V = var − 1/6 is exact
    todo = target < 1.5
    if todo.any():
        m, t = mu[todo], target[todo]
        lo, hi = np.maximum(t - 0.25, 0.0), np.maximum(t, 0.0)
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            below = lattice_variance(m, mid) < t
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        V[todo] = 0.5 * (lo + hi)
    return V.reshape(shape)


def sample_counts_fast(rng: np.random.Generator, design: PhaseCounterDesign, delta, sigma, n_draws: int,
                       draw_axis: int = -1) -> np.ndarray:
    """Fast path: draws of C from (3) (integer-valued floats).

    Parameters
    ----------
    rng : numpy.random.Generator
    design : PhaseCounterDesign
    delta : array_like [ticks]
        δ = |φ| R / 2π per link, shape S.
    sigma : array_like [ticks]
        σ_ε per link, broadcast with ``delta``.
    n_draws : int
    draw_axis : int
        Where the draw axis goes in the output (default last: shape S + (n_draws,)).
    """
    delta, sigma = np.broadcast_arrays(np.asarray(delta, dtype=float), np.asarray(sigma, dtype=float))
    mu = design.n_edges * delta
    var_count, _ = count_variance(design, sigma, delta)
    scale = np.expand_dims(np.sqrt(solve_lattice_variance(mu, var_count)), draw_axis)
    mu = np.expand_dims(mu, draw_axis)
    shape = list(delta.shape)
    shape.insert(draw_axis % (delta.ndim + 1), int(n_draws))
    X = rng.standard_normal(shape)
    X *= scale
    X += mu
    X += rng.random(shape)
    np.ceil(X, out=X)
    X -= 1.0
    return X


def phase_from_count(design: PhaseCounterDesign, counts, lead) -> np.ndarray:
    """φ̂ = ±π C / (N R) [rad] (minus where the D flip-flop majority says the received signal leads)."""
    sign = np.where(np.asarray(lead, dtype=bool), -design.phase_per_tick(), design.phase_per_tick())
    return sign * np.asarray(counts, dtype=float)
