"""What one run holds between the stages of the one pipeline (:mod:`tracking.studies.platforms`), the same types for
every platform.

* :class:`PreparedRun` — a run up to its filter (a platform's ``prepare``): truth, measurement, σ_w², validity,
  faults, the prior and what its filter starts from, plus one small :class:`PlatformPart` holding only what differs
  between the vehicle (:class:`tracking.studies.vehicle_run.VehiclePart`) and the robot
  (:class:`tracking.studies.robot_run.RobotPart`);
* :class:`FilteredRun` — its filter's output (a platform's ``filter``);
* :class:`RunBounds` — its bounds on the truth (a platform's ``bounds``);

and :func:`tracking.studies.finish.finish_run` turns the three into the run's result.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from tracking.filters.protocol import FilterRun
from tracking.studies.config import StudyConfig
from tracking.studies.faults import InjectedFaults


class PlatformPart(Protocol):
    """What differs between platforms in a prepared run and its result.

    Attributes
    ----------
    result_class : type
        :class:`tracking.studies.results.RunResult` or its subclass with the platform's extra fields.
    axis_names : tuple of str
        The tracked point's axes, the result's ``axis`` dimension.
    axes : tuple of int
        The state entries of those axes (the error, σ and bound columns).
    state_names : tuple of str
        The state's entries.
    angular_states : (nx,) bool
        State entries whose errors wrap to (−π, π].
    """

    @property
    def result_class(self) -> type: ...

    @property
    def axis_names(self) -> tuple: ...

    @property
    def axes(self) -> tuple: ...

    @property
    def state_names(self) -> tuple: ...

    @property
    def angular_states(self) -> np.ndarray: ...

    def result_extras(self, prep: PreparedRun, filtered: FilteredRun, bounds: RunBounds) -> dict[str, Any]:
        """The fields of :attr:`result_class` that the common finish does not set (keyword → value)."""


@dataclass(frozen=True)
class PreparedRun:
    """One run up to its filter, on any platform (module docstring).

    Arrays are time-major over the window's n steps and the m observations.

    Attributes
    ----------
    config : StudyConfig
    ss : numpy.random.SeedSequence
        The run's seed.
    t_start : float [s]
        ``time.perf_counter()`` when the run started (its wall time).
    notes : list of str
        The run's notes (its filter may append more).
    t : (n,) [s]
    obs : observation function
        The method's (vehicle: :func:`tracking.methods.observation.observation_function`; robot:
        :class:`tracking.methods.rss.SimoObservation`).
    process : process model
        The filter's (:class:`tracking.models.vehicle.ProcessModel`, :class:`tracking.models.robot.RobotProcessModel`).
    X_true : (n, nx)
        The truth.
    z : (n, m)
        The measurement after the injected faults (NaN where none).
    z_filter : (n, m)
        What the filter takes (the robot leaves out step 0 when its snapshot MLE started the track).
    R_filter : (n, m) or None
        The R the filter uses; None: the platform's filter sets it itself (the robot's at its predicted state).
    sigma_w2 : (n, m)
        σ_w², the variances at the truth that set the bounds (NaN where not observed).
    bias : (n, m)
        The sample bias of the measurement (0 for an analytic noise model).
    valid_obs : (n, m) bool
        Observations inside the method's validity at the truth.
    valid : (n,) bool
    reason : (n,) str
        Why a step is not valid ("" where it is).
    received_power : array
        The first member's received power.
    member_snr : list of arrays
        Every member's SNR.
    faults : InjectedFaults or None
        The injected dropouts and outliers (None: nothing injected, a measurement table's run).
    n_invalid : int
    measurement_wall : float [s]
    P0 : (nx, nx)
        The filter's prior covariance.
    x_hat0 : (nx,)
        The filter's initial estimate.
    inputs : (n, nx) or None
        A matched truth's known process input.
    offsets : (n, nx) or None
        The re-initiator's back-step over the known input.
    initiator : object or None
        The track (re-)initiator (:class:`tracking.filters.initiation.FixInitiator`).
    correlations : (n, m, m) or None
        The observations' correlations.
    part : PlatformPart
        What only this platform has.
    """

    config: StudyConfig
    ss: np.random.SeedSequence
    t_start: float
    notes: list[str]
    t: np.ndarray
    obs: Any
    process: Any
    X_true: np.ndarray
    z: np.ndarray
    z_filter: np.ndarray
    R_filter: np.ndarray | None
    sigma_w2: np.ndarray
    bias: np.ndarray
    valid_obs: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    received_power: np.ndarray
    member_snr: list[np.ndarray]
    faults: InjectedFaults | None
    n_invalid: int
    measurement_wall: float
    P0: np.ndarray
    x_hat0: np.ndarray
    inputs: np.ndarray | None
    offsets: np.ndarray | None
    initiator: Any
    correlations: np.ndarray | None
    part: PlatformPart


@dataclass(frozen=True)
class FilteredRun:
    """A prepared run's filter output.

    Attributes
    ----------
    run : FilterRun
    residual, residual_var : (n, m)
        Per-observation residuals and their variances (NaN where not available: loose coupling).
    R : (n, m)
        The R the filter used.
    used : (n, m) bool
        The observations its updates used.
    extras : mapping
        Result fields only this platform's filter gives (the robot's fixed-point record).
    """

    run: FilterRun
    residual: np.ndarray
    residual_var: np.ndarray
    R: np.ndarray
    used: np.ndarray
    extras: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunBounds:
    """A run's bounds on its truth.

    Attributes
    ----------
    sqrt_crlb : (n, k)
        √ of the snapshot CRLB of the tracked point's axes.
    pcrlb : (n, nx, nx) or None
        The posterior CRLB (None: not computed).
    sqrt_pcrlb : (n, k)
        √ of its diagonal on the axes (NaN without it).
    extras : mapping
        Result fields of bounds only this platform has (the robot's variance-only bounds).
    """

    sqrt_crlb: np.ndarray
    pcrlb: np.ndarray | None
    sqrt_pcrlb: np.ndarray
    extras: Mapping[str, Any] = field(default_factory=dict)

    def copy(self) -> RunBounds:
        """The same bounds in arrays of their own (a bound shared by several runs)."""
        return RunBounds(self.sqrt_crlb.copy(), None if self.pcrlb is None else self.pcrlb.copy(),
                         self.sqrt_pcrlb.copy(), dict(self.extras))
