"""A platoon chain study: every follower tracks its predecessor, and the leader's position is composed along the chain.

A config whose scenario is ``platoon-chain`` (:mod:`scenarios.chain`) is run link by link: link i (ego = vehicle i,
target = vehicle i − 1) is one :func:`tracking.studies.tracked_run.run_study` of the same config with the scenario
override ``link=i`` — the pair scenario, its own measurements, validity, σ_w², filter and bounds, nothing changed.
Seeds: link 1 uses the run's seed itself (so with N = 2 the chain is the pair study bit for bit), link i ≥ 2 the child
``LINK_SEED_CHILD + i`` of the run's SeedSequence (disjoint from the children 0 … 4 a run draws from).

Composed quantity of follower k: the leader's TX1 in follower k's ego frame, Q_k, composed over links 1 … k
(:mod:`tracking.models.pose_composition`) from each link's (x11, y11, ψ):

* the estimate Q̂_k from the filters' estimates, its covariance Σ_k = Σ_i J_ki P_i J_kiᵀ (J at the estimates, P_i
  the filter's marginal covariance of (x11, y11, ψ) of link i);
* the truth Q_k from the links' truths (for a scenario truth this is the road-frame geometry,
  ``leader_tx1`` of :class:`scenarios.chain.ChainScenario`);
* the composed bound B_k = Σ_i J_ki B_i J_kiᵀ, J at the truth and B_i the (x11, y11, ψ) block of link i's PCRLB.
  The links are independent (their own measurement noise, their own process models), so the joint information of
  all links' states is block-diagonal, its inverse is the block-diagonal of the links' bounds, and the bound of the
  function Q_k of the joint state is ∇Q_k B ∇Q_kᵀ (the information inequality of a function of the parameters,
  first order at the truth), which is the sum above;
* the composed NEES (Q̂_k − Q_k)ᵀ Σ_k⁻¹ (Q̂_k − Q_k), dof 2.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

import scenarios
from tracking.errors import TrackingError
from tracking.methods.registry import METHODS
from tracking.methods.spec import MethodSpec
from tracking.metrics.consistency import anees, chi2_interval
from tracking.models.pose_composition import compose_chain, composed_covariance
from tracking.models.vehicle import IPSI, IX, IY
from tracking.studies.config import StudyConfig
from tracking.studies.scenario_input import scenario_by_name
from tracking.studies.seeds import seed_sequence
from tracking.studies.study_setup import StudyShared, prepare_study
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache

LINK_SEED_CHILD = 1000
"""Link i ≥ 2 of a run draws from child ``LINK_SEED_CHILD + i`` of the run's SeedSequence."""

POSE = [IX, IY, IPSI]
"""The link state entries that compose: (x11, y11, ψ)."""

__all__ = ["ChainMonteCarlo", "ChainResult", "LINK_SEED_CHILD", "chain_monte_carlo", "is_chain", "link_config",
           "link_seed", "n_vehicles", "prepare_chain", "run_chain"]


def is_chain(config: StudyConfig) -> bool:
    """True for a chain scenario (:data:`scenarios.CHAIN_SCENARIOS`)."""
    return config.scenario in scenarios.CHAIN_SCENARIOS


def n_vehicles(config: StudyConfig) -> int:
    """N of a chain config (its ``n_vehicles`` override, else the scenario's default)."""
    overrides = dict(config.scenario_overrides)
    return int(overrides.get("n_vehicles", scenarios.parameters(config.scenario)["n_vehicles"]))


def link_config(config: StudyConfig, i: int) -> StudyConfig:
    """The pair study of link i: the same config with the scenario override ``link=i``."""
    if not is_chain(config):
        raise TrackingError(f"scenario must be one of {list(scenarios.CHAIN_SCENARIOS)} for a chain study, got "
                            f"{config.scenario!r}")
    overrides = {k: v for k, v in config.scenario_overrides if k != "link"}
    overrides["link"] = int(i)
    return config.with_(scenario_overrides=tuple(sorted(overrides.items())))


def link_seed(ss: np.random.SeedSequence, i: int) -> np.random.SeedSequence:
    """The SeedSequence of link i of a run with SeedSequence ``ss`` (module docstring)."""
    if i == 1:
        return ss
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (LINK_SEED_CHILD + int(i),),
                                  pool_size=ss.pool_size)


def prepare_chain(config: StudyConfig, cache: VarianceCache | None = None,
                  registry: Mapping[str, MethodSpec] = METHODS) -> tuple[StudyShared, ...]:
    """The seed-independent work of every link (:func:`tracking.studies.study_setup.prepare_study`), links 1 … N − 1."""
    return tuple(prepare_study(link_config(config, i), cache, registry) for i in range(1, n_vehicles(config)))


@dataclass(frozen=True)
class ChainResult:
    """A chain run: the links' runs and the composed leader position of every follower.

    Attributes
    ----------
    config : StudyConfig
        The chain's config (scenario ``platoon-chain``).
    links : tuple of RunResult
        ``links[k − 1]`` = follower k tracking vehicle k − 1.
    t : (n,) [s]
        The steps every link tracked.
    offset : (2,) [m]
        o of :func:`scenarios.chain.rx1_from_tx1`.
    truth, estimate : (n, K, 2) [m]
        Q_k and Q̂_k, K = N − 1 followers.
    covariance : (n, K, 2, 2) [m²]
        Σ_k (module docstring).
    bound : (n, K, 2, 2) [m²] or None
        B_k, the composed PCRLB (None without the links' PCRLB).
    bound_translation : (n, K, 2, 2) [m²] or None
        B_k with every link's ψ row and column set to 0: the part of the bound that the links' position errors
        alone contribute (√k times link 1's for equal, independent links).
    nees : (n, K)
        Composed NEES, dof 2 (NaN where an estimate is not finite).
    """

    config: StudyConfig
    links: tuple
    t: np.ndarray
    offset: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    covariance: np.ndarray
    bound: np.ndarray | None
    bound_translation: np.ndarray | None
    nees: np.ndarray

    @property
    def n_followers(self) -> int:
        return len(self.links)

    @property
    def error(self) -> np.ndarray:
        """Q̂_k − Q_k, (n, K, 2) [m]."""
        return self.estimate - self.truth

    def followers(self) -> list[dict]:
        """Per follower k (JSON-ready): ``rmse`` (2-D RMSE of its own link's TX1), ``rmse_composed`` (2-D RMSE of
        Q̂_k), ``sqrt_pcrlb_composed`` (√ of the time mean of tr B_k), ``sqrt_pcrlb`` (its link's 2-D √PCRLB),
        ``sigma_composed`` (√ of the time mean of tr Σ_k), ``nees_composed`` (time mean, dof 2) [m]."""
        out = []
        for k, link in enumerate(self.links):
            e = self.error[:, k]
            own = np.hypot(link.error_x, link.error_y)
            pc = (np.full(self.t.shape, np.nan) if link.pcrlb is None
                  else link.pcrlb[:, IX, IX] + link.pcrlb[:, IY, IY])
            out.append({
                "follower": k + 1,
                "rmse": _rms(own),
                "rmse_composed": _rms(np.hypot(e[:, 0], e[:, 1])),
                "sqrt_pcrlb": float(np.sqrt(np.nanmean(pc))) if np.any(np.isfinite(pc)) else float("nan"),
                "sqrt_pcrlb_composed": _sqrt_mean_trace(self.bound, k),
                "sigma_composed": _sqrt_mean_trace(self.covariance, k),
                "nees_composed": _nanmean(self.nees[:, k]),
                "diverged": bool(link.diverged),
            })
        return out


def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.nanmean(a**2))) if np.any(np.isfinite(a)) else float("nan")


def _nanmean(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmean(a)) if np.any(np.isfinite(a)) else float("nan")


def _sqrt_mean_trace(C, k: int) -> float:
    if C is None:
        return float("nan")
    tr = C[:, k, 0, 0] + C[:, k, 1, 1]
    return float(np.sqrt(np.nanmean(tr))) if np.any(np.isfinite(tr)) else float("nan")


def _common_steps(links) -> list[np.ndarray]:
    """Indices into each link's steps of the times every link tracked (the windows of ``start="valid"`` may
    differ between links)."""
    t = links[0].t
    for r in links[1:]:
        t = np.intersect1d(t, r.t)
    if t.size == 0:
        raise TrackingError("the links of the chain share no tracked step (their valid windows do not overlap)")
    return [np.searchsorted(r.t, t) for r in links]


def compose_results(config: StudyConfig, links: tuple, offset) -> ChainResult:
    """The composed quantities (module docstring) of the links' runs."""
    idx = _common_steps(links)
    t = links[0].t[idx[0]]

    def stack(get):
        return np.stack([get(r)[ix] for r, ix in zip(links, idx)], axis=1)

    x_true = stack(lambda r: r.x_true[:, POSE])
    x_est = stack(lambda r: r.x_est[:, POSE])
    P_est = stack(lambda r: r.P_est[:, POSE][:, :, POSE])
    truth, J_true = compose_chain(x_true, offset)
    estimate, J_est = compose_chain(x_est, offset)
    covariance = composed_covariance(J_est, P_est)
    bound = translation = None
    if all(r.pcrlb is not None for r in links):
        B = stack(lambda r: r.pcrlb[:, POSE][:, :, POSE])
        bound = composed_covariance(J_true, B)
        B = B.copy()
        B[..., 2, :] = 0.0
        B[..., :, 2] = 0.0
        translation = composed_covariance(J_true, B)
    e = estimate - truth
    nees = np.full(e.shape[:2], np.nan)
    ok = np.all(np.isfinite(e), axis=-1) & np.all(np.isfinite(covariance), axis=(-2, -1))
    if np.any(ok):
        nees[ok] = np.einsum("ma,ma->m", e[ok], np.linalg.solve(covariance[ok], e[ok][..., None])[..., 0])
    return ChainResult(config=config, links=tuple(links), t=t, offset=np.asarray(offset, dtype=float), truth=truth,
                       estimate=estimate, covariance=covariance, bound=bound, bound_translation=translation,
                       nees=nees)


def chain_offset(config: StudyConfig) -> np.ndarray:
    """o of the chain's bodies (:func:`scenarios.chain.rx1_from_tx1`)."""
    overrides = {k: v for k, v in config.scenario_overrides if k not in ("link", "n_vehicles")}
    return scenario_by_name(config.scenario, tuple(sorted({**overrides, "n_vehicles": 2}.items()))).rx1_from_tx1


def run_chain(config: StudyConfig, seed=None, cache: VarianceCache | None = None,
              registry: Mapping[str, MethodSpec] = METHODS,
              shared: tuple[StudyShared, ...] | None = None) -> ChainResult:
    """One chain run (module docstring): every link's :func:`run_study`, then the composition.

    Parameters
    ----------
    config : StudyConfig
        Scenario ``platoon-chain`` (``scenario_overrides`` set N, gaps, speeds).
    seed : int or numpy.random.SeedSequence, optional
        The run's seed (``config.seed`` if None).
    cache : VarianceCache, optional
    registry : mapping
    shared : tuple of StudyShared, optional
        :func:`prepare_chain` of ``config``, done once for the runs of a study.
    """
    ss = seed_sequence(config.seed if seed is None else seed)
    cache = VarianceCache() if cache is None else cache
    K = n_vehicles(config) - 1
    if shared is not None and len(shared) != K:
        raise TrackingError(f"shared must hold the set-up of each of the {K} links, got {len(shared)}")
    links = tuple(run_study(link_config(config, i), link_seed(ss, i), cache, registry,
                            None if shared is None else shared[i - 1]) for i in range(1, K + 1))
    return compose_results(config, links, chain_offset(config))


@dataclass(frozen=True)
class ChainMonteCarlo:
    """M chain runs: per follower the composed ANEES (dof 2) with its M-run interval, the composed RMSE and bound.

    Attributes
    ----------
    config : StudyConfig
    runs, seed : int
    t : (n,) [s]
    anees : tuple of AverageConsistency
        One per follower (:func:`tracking.metrics.consistency.anees` of the composed NEES, n_x = 2).
    rmse_composed_t, sqrt_pcrlb_composed_t : (K, n) [m]
        Per step, over the runs: √(mean_m |Q̂_k − Q_k|²) and √(mean_m tr B_k).
    sqrt_pcrlb_translation_t : (K, n) [m]
        √(mean_m tr) of ``ChainResult.bound_translation``.
    rmse_t : (K, n) [m]
        The links' own 2-D RMSE per step.
    diverged : (K,) int
        Runs whose link k diverged.
    """

    config: StudyConfig
    runs: int
    seed: int
    t: np.ndarray
    anees: tuple
    rmse_composed_t: np.ndarray
    sqrt_pcrlb_composed_t: np.ndarray
    sqrt_pcrlb_translation_t: np.ndarray
    rmse_t: np.ndarray
    diverged: np.ndarray

    def followers(self) -> list[dict]:
        """Per follower (JSON-ready): ``anees``, ``anees_interval`` ([lo, hi], the M-run interval of one step as
        ``mc``'s own ANEES), ``anees_inside``, ``anees_final`` and its interval, ``rmse``, ``rmse_composed``,
        ``sqrt_pcrlb_composed`` [m] (time-averaged: √ of the mean square over the steps), ``diverged``."""
        out = []
        for k, a in enumerate(self.anees):
            iv = a.time_average_interval if a.runs == 1 else _one_step_interval(a)
            out.append({
                "follower": k + 1, "anees": a.time_average, "anees_interval": iv.as_list(),
                "anees_inside": iv.contains(a.time_average), "anees_final": a.final,
                "anees_final_interval": a.final_interval.as_list(), "anees_fraction_inside": a.fraction_inside,
                "rmse": _rms(self.rmse_t[k]), "rmse_composed": _rms(self.rmse_composed_t[k]),
                "sqrt_pcrlb_composed": _rms(self.sqrt_pcrlb_composed_t[k]),
                "sqrt_pcrlb_translation": _rms(self.sqrt_pcrlb_translation_t[k]), "diverged": int(self.diverged[k])})
        return out


def _one_step_interval(a):
    """The M-run interval of one step with the fewest runs (``mc``'s convention for its ANEES, conservative for
    the time average: :mod:`tracking.studies.montecarlo`)."""
    m = int(a.runs_per_step[a.runs_per_step > 0].min())
    return chi2_interval(2 * m, m, a.confidence)


def chain_monte_carlo(config: StudyConfig, runs: int, seed: int = 0, cache: VarianceCache | None = None,
                      registry: Mapping[str, MethodSpec] = METHODS, confidence: float = 0.95,
                      progress=None) -> ChainMonteCarlo:
    """M chain runs, run m with child m of ``SeedSequence(seed).spawn(runs)`` (as ``mc``), serially, the links'
    set-up prepared once (:func:`prepare_chain`).

    ``progress``: optional callable ``(done, runs)`` after each run.
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise TrackingError(f"runs must be an integer >= 1, got {runs!r}")
    cache = VarianceCache() if cache is None else cache       # the study's memo, for its set-up and its runs
    shared = prepare_chain(config, cache, registry)
    children = np.random.SeedSequence(int(seed)).spawn(int(runs))
    nees, err2, bound, trans, own2, diverged = [], [], [], [], [], None
    t = None
    for m, child in enumerate(children):
        res = run_chain(config, child, cache, registry, shared)
        if t is None:
            t = res.t
            diverged = np.zeros(res.n_followers, dtype=int)
        elif not np.array_equal(t, res.t):
            raise TrackingError("the chain's runs tracked different steps (their links' windows differ)")
        nees.append(res.nees.T)
        err2.append(np.sum(res.error**2, axis=-1).T)
        for acc, B in ((bound, res.bound), (trans, res.bound_translation)):
            acc.append(np.full(res.nees.T.shape, np.nan) if B is None else (B[..., 0, 0] + B[..., 1, 1]).T)
        idx = _common_steps(res.links)
        own2.append(np.stack([(r.error_x**2 + r.error_y**2)[ix] for r, ix in zip(res.links, idx)]))
        diverged += np.array([r.diverged for r in res.links], dtype=int)
        if progress is not None:
            progress(m + 1, runs)
    nees, err2, bound, trans, own2 = (np.stack(a) for a in (nees, err2, bound, trans, own2))      # (M, K, n)
    with np.errstate(invalid="ignore"):
        rmse = np.sqrt(np.nanmean(err2, axis=0))
        sp = np.sqrt(np.nanmean(bound, axis=0))
        sp_trans = np.sqrt(np.nanmean(trans, axis=0))
        own = np.sqrt(np.nanmean(own2, axis=0))
    avg = tuple(anees(nees[:, k], 2, confidence) for k in range(nees.shape[1]))
    return ChainMonteCarlo(config=config, runs=int(runs), seed=int(seed), t=t, anees=avg, rmse_composed_t=rmse,
                           sqrt_pcrlb_composed_t=sp, sqrt_pcrlb_translation_t=sp_trans, rmse_t=own,
                           diverged=diverged)
