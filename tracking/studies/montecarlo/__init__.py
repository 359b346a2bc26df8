"""Monte Carlo consistency studies: M tracked runs of one :class:`~tracking.studies.config.StudyConfig`, serial or on
Dask, saved run by run and resumable.

Seeds and scheduling
--------------------
Run i always gets child i of ``numpy.random.SeedSequence(seed).spawn(runs)`` and is computed by
``tracking.studies.tracked_run.run_study(config, child_i, cache=...)``, a plain function of (config, seed): the numbers
of a run do not depend on where or when it is computed (serially in this process, on a local Dask cluster of
single-threaded worker processes, or on an existing cluster), and the aggregates are always taken over the runs in index
order, so a study gives bitwise identical arrays whichever way it is scheduled. Children of ``spawn(k)`` are the first k
of ``spawn(M)`` (their spawn key is (i,)), so a study can be extended from k to M runs.

Saved runs and resuming (``out_dir``)
-------------------------------------
``out_dir/study.json`` (the manifest) holds the configuration (every :class:`~tracking.studies.config.StudyConfig` field
except ``cache_dir`` and ``seed``, which change no number of a run: the runner always passes the run's seed), the
study seed, the number of runs requested and a hash of the two (``config_hash``). Each finished run is written as
soon as it finishes, atomically (:func:`tracking.io.atomic_write_bytes`), to ``out_dir/run-NNNNNN.npz``: the
per-step arrays the aggregates need (:class:`RunRecord`) and the hash, seed and index it belongs to. A rerun with
the same ``out_dir``, configuration and seed loads the finished runs and computes only the missing ones (any
``runs``: more extends the study, fewer uses the first ones); a different configuration or seed is refused with the
fields that differ, before anything is written. An interrupted study (Ctrl-C, a killed worker, a crash) therefore
keeps every run that finished. An unreadable or invalid run file (e.g. truncated by a disk that filled up) is
recomputed, with a note naming it; temporaries of an interrupted write are removed when the next study opens the
directory (:mod:`tracking.studies.montecarlo.store`). The directory has one owner: it is claimed (created and
locked) before any run is computed, so a second study on it, in another process or thread, is refused at once. Every
file read back (manifest, run files, variance cache) carries its key and a checksum and is checked before use.

Modules
-------
``records`` (:class:`RunRecord`, the per-run subset on disk), ``aggregate`` (:class:`Aggregates`,
:func:`aggregate_runs`), ``result`` (:class:`MonteCarloResult`), ``identity`` (configuration identity and hash),
``store`` (the ``out_dir`` store), ``resources`` (memory estimate and limit), ``tasks`` (a chunk of runs → their
records, the chunk size),
``cluster`` (Dask clients on loopback), ``runner`` (:func:`run_monte_carlo`).

Shared work and chunks
----------------------
What every run of the study computes alike (:mod:`tracking.studies.study_setup`: for a scenario truth the sampled
variances σ_w², validity, snapshot CRLB, J_z and PCRLB on the truth; for every truth the scenario window, models
and procedures) is prepared once per study by :func:`tracking.studies.study_setup.prepare_study` and passed to every
run. Serially it goes through one :class:`~tracking.studies.variances.VarianceCache` (and, with ``out_dir`` on this
machine, its disk cache ``out_dir/variances/``, so a resumed study does not draw the variances again). On Dask it is
prepared in this process and scattered to every worker once (``Client.scatter(..., broadcast=True)``); the runs are
submitted in chunks of :func:`~tracking.studies.montecarlo.tasks.chunk_size` runs per task
(ceil(missing / (4 · workers)), at most 16), and each chunk's runs are saved as soon as the chunk returns.
``broadcast_variances=False`` prepares the shared work in each chunk instead, through a memo of the study's that
is scattered to every worker (one variance draw per worker). :attr:`MonteCarloResult.variance_computations` counts
the variance cache misses of the study. The numbers do not depend on any of this.

Aggregates (:func:`aggregate_runs`, confidence 95 % two-sided by default)
-----------------------------------------------------------------------
With M runs, run m, step k:

* **ANEES** (:func:`tracking.metrics.consistency.anees`): per step ANEES_k = mean over runs of NEES_mk, M · ANEES_k ~
  χ²(M n_x). ``anees`` is the time average over every (run, step) with a finite NEES; ``anees_interval`` is the
  M-run interval of one step, chi2.ppf([α/2, 1 − α/2], M n_x) / M, with M the fewest runs contributing at a step
  (the runs used). Estimation errors are correlated in time, so the time average is not χ²(n M n_x)/(n M) (that
  interval is too narrow); it is an average of equally distributed per-step values, no more dispersed than one of
  them (Jensen), so the one-step interval is conservative for it — the argument :mod:`tracking.metrics.consistency`
  makes for the efficiency ratio. The exact one-step test at the last step (``anees_final``) and the fraction of
  steps inside their own intervals are given too.
* **ANIS** (:func:`tracking.metrics.consistency.anis`): innovations of a consistent filter are white, so Σ_{m,k}
NIS_mk ~
  χ²(Σ_{m,k} n_z,mk) exactly: ``anis`` = that sum over the number of (run, step) pairs with an attempted update
  (gated updates included), ``anis_interval`` = chi2.ppf([α/2, 1 − α/2], Σ n_z) / count; read it against the
  mean dof ``anis_dof``. ``anis_accepted`` is the mean over the accepted updates only, against the χ² truncated at
  the gate (``anis_accepted_interval``, :func:`tracking.metrics.consistency.accepted_anis`): with injected outliers
  the gate rejects them and their NIS, hundreds each, would otherwise dominate ``anis``.
* **RMSE** per step over the runs with a finite error, RMSE_k = √(mean_m e_mk²); time-averaged RMSE =
  √(mean_k RMSE_k²) over the steps where it is defined. **√PCRLB** per step = √(mean_m PCRLB_mk) (the bound is
  evaluated on each run's truth), time-averaged the same way, √(mean_k PCRLB_k), so that (RMSE / √PCRLB)² is the
  ratio of the summed mean square error to the summed bound. The time-averaged normalised ratio
  √(mean e²/PCRLB) with the sampling range of an efficient estimator (:func:`tracking.metrics.consistency.efficiency`)
  is
  given as well.
* **Invalid steps** (the method's procedure invalid, or measurement dropped: predict-only) keep their estimate,
  NEES, error and PCRLB (prediction only) and so count in ANEES, RMSE and √PCRLB; they have no NIS (NaN, dof 0)
  and do not count in ANIS. A step where a quantity is NaN in every run (a filter stopped by a non-finite state)
  is NaN in the per-step array and left out of that quantity's time average. Diverged runs are *not* dropped:
  they count in every aggregate, and their number is reported (``diverged``).
"""


from tracking.studies.montecarlo.aggregate import CONFIDENCE, EFFICIENCY_CONFIDENCE, Aggregates, aggregate_runs
from tracking.studies.montecarlo.identity import HASH_EXCLUDED, config_hash, config_identity, shares_variances
from tracking.studies.montecarlo.records import RunRecord
from tracking.studies.montecarlo.resources import check_study_size, memory_limit
from tracking.studies.montecarlo.runner import run_monte_carlo
from tracking.studies.montecarlo.store import FORMAT_VERSION, MANIFEST, RUN_FILE, VARIANCE_DIR, check_out_dir
from tracking.studies.montecarlo.tasks import child_seed, chunk_size, compute_chunk, compute_run
from tracking.studies.results import MonteCarloResult

__all__ = ["CONFIDENCE", "EFFICIENCY_CONFIDENCE", "FORMAT_VERSION", "HASH_EXCLUDED", "MANIFEST", "RUN_FILE",
           "VARIANCE_DIR", "Aggregates", "MonteCarloResult", "RunRecord", "aggregate_runs", "check_out_dir",
           "check_study_size", "child_seed", "chunk_size", "compute_chunk", "compute_run", "config_hash",
           "config_identity", "memory_limit", "run_monte_carlo", "shares_variances"]
