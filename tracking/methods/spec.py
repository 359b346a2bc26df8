"""What a localization method is to the tracker: :class:`MethodSpec` (one frozen dataclass per method).

A method is an observation model G(P) with its Jacobian (:mod:`measurement.geometry`, or a user's own), a
signal-level measurement procedure (:mod:`measurement.procedures`, or a user's own) and a map from the tracking
state x to the model's parameter vector P(x) with ∂P/∂x; the tracker's measurement function is
h(x) = G(P(x)), H = ∂G/∂P · ∂P/∂x (tightly coupled). Everything else the project does with a method — the CLI's
choices, bound sweeps, snapshot and fused bounds, figure styles, the scenarios where its assumptions fail, the
loosely coupled position fix — reads these fields, so a new method is one spec and one
:func:`tracking.methods.registry.register_method` call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from tracking.errors import TrackingError

PLATFORMS = ("vehicle", "robot")
"""What a method tracks: the target vehicle's relative pose (000) or the indoor robot's receiver (001/002)."""


def _no_reasons() -> Mapping[str, str]:
    return MappingProxyType({})


@dataclass(frozen=True)
class MethodSpec:
    """One localization method as the tracker sees it.

    Attributes
    ----------
    name : str
        Registry name (lower case, no '+': ``"pdoa"``, ``"rtof"``, ``"aoa2"``, ``"aoa1"``, ``"rss"``).
    model_factory : callable (L, D) -> observation model
        Builds the observation model (``h``, ``jacobian``, ``parameter_names``, ``observation_names``,
        ``angular``) for receiver / transmitter separations L, D [m] (vehicle methods).
    procedure_factory : callable (**options) -> Procedure
        Builds the signal-level measurement procedure (:class:`measurement.procedures.base.Procedure`).
    parameters : callable (X (n, nx), D, dt) -> (P (n, p), ∂P/∂x (n, p, nx))
        State → P map and its Jacobian.
    true_parameters : callable (X_true (n, nx), D, dt) -> P (n, p), optional
        The true P along a true state sequence (default: the state map). AoA1 takes its previous instant from the
        previous true state instead of the back-step.
    parameters_from_tx : callable (tx (n, 2, 2), D) -> (P (n, p), ok (n,) bool)
        The true P from a scenario's TX positions (bound sweeps; ``ok`` marks steps where P is defined).
    snapshot_names : tuple[str, ...]
        The name of each entry of P in the platform's shared snapshot vocabulary (vehicles: ``x11``, ``y11``,
        ``x12``, ``y12`` at t and ``x11@prev`` … at t − Δt). A fusion's snapshot vector is the union of its members'
        names; its Fisher information is the sum of theirs placed at those names (000 eq. 17 over independent
        observations).
    invalid_scenarios : Mapping[str, str]
        Scenario name → why the method's assumptions fail there (000 Section IV).
    platform : str
        ``"vehicle"`` or ``"robot"`` (:data:`PLATFORMS`).
    style : Mapping[str, str]
        Matplotlib style of the method's curves: ``color``, ``label`` (and optionally ``marker``).
    requires_parallel, requires_constant_heading, requires_no_sideslip : bool
        Constraints a matched truth must satisfy (PDoA: ψ ≡ 0; AoA1: constant ψ over Δt and no sideslip).
    previous_instant : bool
        P holds positions at the previous step (AoA1): the true P takes them from the previous true state.
    kernel : tracking.methods.kernels.StateKernel, optional
        h and H = ∂h/∂x straight from the state, on one state or a stack (``h(X, L, D, dt, offset=None)``,
        ``h_and_jacobian(X, L, D, dt, offset=None)``): the filters' per-step call, a Monte Carlo chunk's
        linearisation, a UKF's sigma points; the model composition G(P(x)), ∂G/∂P · ∂P/∂x is used if None.
    delayed_kernel : tracking.methods.kernels.DelayedKernel, optional
        A method with ``previous_instant``: h on the current state and the clone ``prev`` = S x_{k−d} of the
        delayed-state filter (:mod:`tracking.models.delayed_state`), with both Jacobians (``h(X, prev, L, D)``,
        ``h_and_jacobian(X, prev, L, D)`` → (h, H_now, H_prev)).
    clone : tuple[int, ...]
        The state components S that the delayed-state filter clones for this method (AoA1: x11, y11, ψ).
    description : str
        One line for ``--help`` and listings.
    """

    name: str
    model_factory: Callable | None = None
    procedure_factory: Callable | None = None
    parameters: Callable | None = None
    true_parameters: Callable | None = None
    parameters_from_tx: Callable | None = None
    snapshot_names: tuple[str, ...] = ()
    invalid_scenarios: Mapping[str, str] = field(default_factory=_no_reasons)
    platform: str = "vehicle"
    style: Mapping[str, str] = field(default_factory=_no_reasons)
    requires_parallel: bool = False
    requires_constant_heading: bool = False
    requires_no_sideslip: bool = False
    previous_instant: bool = False
    kernel: object | None = None
    delayed_kernel: object | None = None
    clone: tuple = ()
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name != self.name.strip().lower() \
                or "+" in self.name:
            raise TrackingError(f"method name must be a non-empty lower-case string without '+', got {self.name!r}")
        if self.platform not in PLATFORMS:
            raise TrackingError(f"platform of method {self.name!r} must be one of {list(PLATFORMS)}, got "
                                f"{self.platform!r}")
        if self.platform == "vehicle":
            for attr in ("model_factory", "procedure_factory", "parameters"):
                if not callable(getattr(self, attr)):
                    raise TrackingError(f"method {self.name!r}: {attr} must be callable for a vehicle method")
        if len(set(self.snapshot_names)) != len(tuple(self.snapshot_names)):
            raise TrackingError(f"method {self.name!r}: snapshot_names must name every entry of P once, got "
                                f"{self.snapshot_names!r}")
        object.__setattr__(self, "invalid_scenarios", MappingProxyType(dict(self.invalid_scenarios)))
        object.__setattr__(self, "style", MappingProxyType(dict(self.style)))
        object.__setattr__(self, "snapshot_names", tuple(self.snapshot_names))

    def validity_in(self, scenario: str) -> tuple[bool, str]:
        """(valid, reason) of this method in a named scenario (reason '' when valid)."""
        reason = self.invalid_scenarios.get(scenario, "")
        return (not reason), reason

    @property
    def label(self) -> str:
        """Display name (``style['label']``, else the upper-case name)."""
        return self.style.get("label", self.name.upper())

    def truth(self, X_true: np.ndarray, D: float, dt: float, lag: int = 1) -> np.ndarray:
        """The true P along ``X_true`` (n, nx): :attr:`true_parameters`, else the state map. ``dt`` is the method's
        Δt; a method with :attr:`previous_instant` takes its earlier instant ``lag`` steps back."""
        if self.true_parameters is not None:
            if self.previous_instant:
                return self.true_parameters(X_true, D, dt, lag)
            return self.true_parameters(X_true, D, dt)
        return self.parameters(X_true, D, dt)[0]
