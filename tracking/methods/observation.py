"""The tracker's measurement function h(x) = stacked G_i(P_i(x)) of one vehicle method or a fusion, H = ∂h/∂x.

:func:`observation_function` builds it from the registered specs (:mod:`tracking.methods.registry`): each member's
observation model G (000 eq. 6, 8, 10, 12-13) evaluated at P(x) from its state map, with the kernels of
:mod:`tracking.methods.kernels` for the filters' calls (one state or a stack). A fusion stacks the members'
observations in the order given, member-prefixed (``"rtof.d11"``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.methods.registry import METHODS, method_specs
from tracking.methods.spec import MethodSpec
from tracking.models.vehicle import NX


def as_states(X) -> tuple[np.ndarray, bool]:
    X = np.asarray(X, dtype=float)
    if X.ndim == 1 and X.shape[0] == NX:
        return X[None, :], True
    if X.ndim == 2 and X.shape[1] == NX:
        return X, False
    raise TrackingError(f"state must have shape ({NX},) or (n, {NX}), got shape {X.shape}")



@dataclass(frozen=True)
class ObservationFunction:
    """h(x) = stacked G_i(P_i(x)) of one method or a fusion, with H = ∂h/∂x.

    Build with :func:`observation_function`. ``h`` / ``jacobian`` accept a state (6,) or a stack (n, 6).

    Attributes
    ----------
    name : str
        ``"rtof"`` or ``"rtof+aoa2"``.
    methods : tuple[str, ...]
    models : tuple
        The :mod:`measurement.geometry` models, one per member.
    observation_names : tuple[str, ...]
        Member-prefixed for a fusion (``"rtof.d11"``), the model's names otherwise.
    angular : (m,) bool
    slices : tuple[slice, ...]
        Where each member's observations sit in the stacked vector.
    L, D, dt : float
    """

    name: str
    methods: tuple[str, ...]
    models: tuple
    specs: tuple
    observation_names: tuple[str, ...]
    angular: np.ndarray
    slices: tuple
    L: float
    D: float
    dt: float

    @property
    def n_obs(self) -> int:
        return len(self.observation_names)

    @property
    def any_angular(self) -> bool:
        return bool(np.any(self.angular))

    def parameters(self, X) -> tuple[np.ndarray, ...]:
        """Each member's P(x), (p,) or (n, p)."""
        Xs, single = as_states(X)
        out = tuple(spec.parameters(Xs, self.D, self.dt)[0] for spec in self.specs)
        return tuple(P[0] for P in out) if single else out

    def h(self, X) -> np.ndarray:
        """h(x) through the observation models (validated), (m,) or (n, m) [m or rad]."""
        Xs, single = as_states(X)
        G = np.concatenate([model.h(spec.parameters(Xs, self.D, self.dt)[0])
                            for spec, model in zip(self.specs, self.models)], axis=1)
        return G[0] if single else G

    def h_batch(self, X: np.ndarray, offset=None) -> np.ndarray:
        """h on a stack of states (n, 6) → (n, m) by the members' kernels (no validation; the UKF's sigma points).

        ``offset`` (6,): known shift of the previous state (F⁻¹ u of a known input), used by members whose P holds
        the previous instant (AoA1); ignored by the others.
        """
        X = np.asarray(X, dtype=float)
        out = []
        for spec, model in zip(self.specs, self.models):
            if spec.kernel is not None:
                out.append(spec.kernel.h(X, self.L, self.D, self.dt, offset if spec.previous_instant else None))
            else:
                out.append(model.h(spec.parameters(X, self.D, self.dt)[0]))
        return out[0] if len(out) == 1 else np.concatenate(out, axis=1)

    def jacobian(self, X) -> np.ndarray:
        """H = ∂h/∂x = ∂G/∂P · ∂P/∂x, (m, 6) or (n, m, 6)."""
        Xs, single = as_states(X)
        blocks = []
        for spec, model in zip(self.specs, self.models):
            P, dP = spec.parameters(Xs, self.D, self.dt)
            blocks.append(np.einsum("nmp,npx->nmx", model.jacobian(P), dP))
        H = np.concatenate(blocks, axis=1)
        return H[0] if single else H

    def h_and_jacobian(self, X, offset=None) -> tuple[np.ndarray, np.ndarray]:
        """(h (…, m), H (…, m, 6)) at one state (6,) or a stack (n, 6) by the members' kernels (no validation): the
        EKF's per-step call, and a Monte Carlo chunk's linearisation (:meth:`h_and_jacobian_batch`). A member
        without a kernel goes through its model, G(P(x)) and ∂G/∂P · ∂P/∂x.

        ``offset`` (6,) or one per state (n, 6), as in :meth:`h_batch`.
        """
        if len(self.specs) == 1 and self.specs[0].kernel is not None:          # the per-step fast path
            spec = self.specs[0]
            return spec.kernel.h_and_jacobian(X, self.L, self.D, self.dt, offset if spec.previous_instant else None)
        X = np.asarray(X, dtype=float)
        hs, Hs = [], []
        for spec, model in zip(self.specs, self.models):
            if spec.kernel is not None:
                h, H = spec.kernel.h_and_jacobian(X, self.L, self.D, self.dt,
                                                  offset if spec.previous_instant else None)
            else:
                P, dP = spec.parameters(X.reshape(-1, NX), self.D, self.dt)
                h, H = model.h(P), model.jacobian(P) @ dP
                h, H = h.reshape(X.shape[:-1] + h.shape[-1:]), H.reshape(X.shape[:-1] + H.shape[-2:])
            hs.append(h)
            Hs.append(H)
        if len(hs) == 1:
            return hs[0], Hs[0]
        return np.concatenate(hs, axis=-1), np.concatenate(Hs, axis=-2)

    def h_and_jacobian_batch(self, X, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`h_and_jacobian` on a stack of states (n, 6) → (h (n, m), H (n, m, 6)) (the batched EKF's call);
        ``offsets`` (n, 6) one per state."""
        return self.h_and_jacobian(X, offsets)

    def model_h_and_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(h, H) at one state through the validated observation models (reference for the kernels)."""
        return self.h(x), self.jacobian(x)

    def residual(self, z, zhat) -> np.ndarray:
        """z − ẑ with the angular entries wrapped to (−π, π]; shapes (..., m) broadcast."""
        r = np.asarray(z, dtype=float) - np.asarray(zhat, dtype=float)
        if self.any_angular:
            r[..., self.angular] = wrap_angle(r[..., self.angular])
        return r

    def member(self, method: str) -> ObservationFunction:
        """The single-method observation function of one member of a fusion."""
        if method not in self.methods:
            raise TrackingError(f"method must be one of the members {list(self.methods)}, got {method!r}")
        k = self.methods.index(method)
        return _single(self.specs[k], self.models[k], self.L, self.D, self.dt)


def _single(spec: MethodSpec, model, L: float, D: float, dt: float) -> ObservationFunction:
    m = len(model.observation_names)
    return ObservationFunction(
        name=spec.name, methods=(spec.name,), models=(model,), specs=(spec,),
        observation_names=tuple(model.observation_names), angular=np.asarray(model.angular, dtype=bool),
        slices=(slice(0, m),), L=L, D=D, dt=dt)


def observation_function(method: str, L: float, D: float, dt: float,
                         registry: Mapping[str, MethodSpec] = METHODS) -> ObservationFunction:
    """The tracker's measurement function for a method or a fusion (``"rtof+aoa2"``).

    Parameters
    ----------
    method : str
        A name of ``registry`` or several joined by ``+``.
    L, D : float [m]
        Ego receiver / target transmitter separations (> 0).
    dt : float [s]
        Time step (AoA1's Δt; > 0).
    """
    for name, value in (("L", L), ("D", D), ("dt", dt)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise TrackingError(f"{name} must be finite and > 0, got {value!r}")
    L, D, dt = float(L), float(D), float(dt)
    specs = method_specs(method, registry)
    parts = tuple(s.name for s in specs)
    if specs[0].platform != "vehicle":
        raise TrackingError(f"method {method!r}: observation_function builds vehicle methods; the robot's is "
                            "tracking.methods.rss.SimoObservation")
    models = tuple(spec.model_factory(L, D) for spec in specs)
    if len(parts) == 1:
        return _single(specs[0], models[0], L, D, dt)
    names, angular, slices, start = [], [], [], 0
    for spec, model in zip(specs, models):
        m = len(model.observation_names)
        names += [f"{spec.name}.{o}" for o in model.observation_names]
        angular += list(model.angular)
        slices.append(slice(start, start + m))
        start += m
    return ObservationFunction(
        name="+".join(parts), methods=parts, models=models, specs=specs, observation_names=tuple(names),
        angular=np.asarray(angular, dtype=bool), slices=tuple(slices), L=L, D=D, dt=dt)
