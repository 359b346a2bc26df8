"""The filter protocol checked up front: :func:`probe_filter` builds a registered filter once on a small synthetic
problem and refuses it, in one line naming what is missing, before any run.

What it checks (the protocol of :mod:`tracking.filters.protocol`, docs/FILTER_PROTOCOL.md):

* the factory takes ``(obs, process, config, x0, P0)`` and returns an object;
* the object has ``x`` (nx,) and ``P`` (nx, nx), both assignable (the χ² gate restores the prior), and callable
  ``predict`` and ``update``;
* ``update`` takes ``R=``, and ``mask=`` / ``offset=`` where the study needs them (``needs_mask``: a fusion, AoA1,
  ``--dropout``: steps that use part of the observations; ``needs_offset``: AoA1 in a matched study, a known
  previous-state offset);
* after ``predict()`` and ``update(z, R=R)`` it has ``y`` (m,) and ``S`` (m, m) (the NIS and the gate need them);
  after a masked update, ``y`` (k,) and ``S`` (k, k) for the k observations kept.

The synthetic problem is a 4-state constant-velocity target observed through 3 linear observations; a filter is
built for any state dimension from ``process.F`` (nothing is padded), so one that works on a study works on it.
The probe draws no random numbers and changes nothing outside the object it builds.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from tracking.errors import FilterProtocolError
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import get_filter

FACTORY_SIGNATURE = "(obs, process, config, x0, P0)"

_DT = 0.005
_H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class ProbeObservation:
    """Three linear observations of a 4-state target (position x, y and their sum); the names of
    :class:`tracking.methods.observation.ObservationFunction`."""

    name: str = "probe"
    n_obs: int = 3
    angular: tuple = (False, False, False)
    any_angular: bool = False

    def h_and_jacobian(self, x, offset=None) -> tuple[np.ndarray, np.ndarray]:
        return _H @ np.asarray(x, dtype=float), _H.copy()

    def h_batch(self, X, offset=None) -> np.ndarray:
        return np.asarray(X, dtype=float) @ _H.T


@dataclass(frozen=True)
class ProbeProcess:
    """A constant-velocity process model with F, Q, dt (white-acceleration Q of PSD 1 m²/s³)."""

    dt: float = _DT

    @property
    def F(self) -> np.ndarray:
        F = np.eye(4)
        F[0, 2] = F[1, 3] = self.dt
        return F

    @property
    def Q(self) -> np.ndarray:
        dt = self.dt
        q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = q
        Q[np.ix_([1, 3], [1, 3])] = q
        return Q

    def predict_state(self, X) -> np.ndarray:
        return np.asarray(X, dtype=float) @ self.F.T


def _keywords(method) -> tuple[set, bool]:
    """Keyword names ``method`` accepts and whether it takes ``**kwargs`` (all names if it has no signature)."""
    try:
        params = inspect.signature(method).parameters.values()
    except (TypeError, ValueError):
        return set(), True
    names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return names, any(p.kind == p.VAR_KEYWORD for p in params)


def _innovation(filt, name: str, m: int, after: str) -> None:
    """``y`` (m,) and ``S`` (m, m) after an update, else a FilterProtocolError."""
    for member, shape, what in (("y", (m,), "the innovation"), ("S", (m, m), "its covariance")):
        try:
            value = getattr(filt, member)
        except AttributeError:
            value = None
        if value is None:
            raise FilterProtocolError(f"filter {name!r} has no {member} ({what}, shape {shape}) after {after}; the "
                                      "NIS and the chi2 gate need y and S (docs/FILTER_PROTOCOL.md)")
        if np.shape(value) != shape:
            raise FilterProtocolError(f"filter {name!r}: {member} ({what}) must have shape {shape} after {after}, "
                                      f"got {np.shape(value)}")


def probe_filter(name: str, *, needs_mask: str = "", needs_offset: str = "", config: FilterConfig | None = None
                 ) -> None:
    """Refuse filter ``name`` before any run if it does not follow the protocol (module docstring).

    A factory that raises ``AttributeError`` on the synthetic problem reads something of the study's own models
    (the delayed-state process's clones, say) and is checked by its signature only.

    Parameters
    ----------
    name : str
        A registered filter (:func:`tracking.filters.registry.filter_names`).
    needs_mask, needs_offset : str
        Why the study will call ``update(..., mask=...)`` / ``update(..., offset=...)`` (e.g. ``"method aoa1"``);
        empty: it will not, and a filter without the keyword is accepted.
    config : FilterConfig, optional
        The settings the factory receives (default ``FilterConfig(kind=name)``).

    Raises
    ------
    FilterProtocolError
        One line naming the filter and the member, keyword or signature that is missing or wrong.
    TrackingError
        ``name`` is not registered (the valid names listed).
    """
    factory = get_filter(name)
    config = FilterConfig(kind=name) if config is None else config
    obs, process = ProbeObservation(), ProbeProcess()
    x0, P0 = np.array([2.0, 1.0, 0.5, -0.2]), np.diag([0.04, 0.04, 0.25, 0.25])
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        sig = None
    if sig is not None:
        try:
            sig.bind(obs, process, config, x0, P0)
        except TypeError as exc:
            raise FilterProtocolError(f"filter {name!r}: its factory must take {FACTORY_SIGNATURE}, but "
                                      f"{getattr(factory, '__name__', 'it')}{sig} cannot ({exc})") from None
    try:
        filt = factory(obs, process, config, x0.copy(), P0.copy())
    except AttributeError:
        # the filter reads something of the study's own models that the synthetic problem has not (a filter written
        # for the delayed-state process reads its clones): only its signature can be checked before the run
        return
    except Exception as exc:        # a user's factory: its own error becomes the one-line refusal
        raise FilterProtocolError(f"filter {name!r}: factory{FACTORY_SIGNATURE} failed on the protocol probe: "
                                  f"{type(exc).__name__}: {exc}") from None
    for member, what in (("x", "state estimate (nx,)"), ("P", "covariance (nx, nx)"),
                         ("predict", "predict(u=None)"), ("update", "update(z, R=R)")):
        if not hasattr(filt, member):
            raise FilterProtocolError(f"filter {name!r} has no {member} ({what}); a filter needs x, P, predict and "
                                      "update (docs/FILTER_PROTOCOL.md)")
    for member in ("predict", "update"):
        if not callable(getattr(filt, member)):
            raise FilterProtocolError(f"filter {name!r}: {member} must be a method, got "
                                      f"{type(getattr(filt, member)).__name__}")
    if np.shape(filt.x) != (4,) or np.shape(filt.P) != (4, 4):
        raise FilterProtocolError(f"filter {name!r}: x and P must have shapes (nx,) and (nx, nx) (nx from "
                                  f"process.F), got {np.shape(filt.x)} and {np.shape(filt.P)} for nx = 4")
    keywords, any_keyword = _keywords(filt.update)
    for keyword, why in (("R", "the per-step measurement covariance"), ("mask", needs_mask),
                         ("offset", needs_offset)):
        if why and keyword not in keywords and not any_keyword:
            use = (" (an update with some of the observations: z and R restricted to mask)" if keyword == "mask"
                   else " (a known previous-state offset)" if keyword == "offset" else "")
            raise FilterProtocolError(f"filter {name!r}: update() takes no {keyword}= keyword, which {why} "
                                      f"needs{use}")
    z = _H @ x0 + np.array([0.01, -0.02, 0.005])
    R = np.diag([0.01, 0.01, 0.02])
    try:
        filt.predict()
        filt.update(z, R=R)
        _innovation(filt, name, 3, "update(z, R=R)")
        if "mask" in keywords or any_keyword:
            mask = np.array([True, False, True])
            filt.update(z[mask], R=R[np.ix_(mask, mask)], mask=mask)
            _innovation(filt, name, 2, "update(z[mask], R=R[mask][:, mask], mask=mask)")
        if "offset" in keywords or any_keyword:
            filt.update(z, R=R, offset=np.zeros(4))
        filt.x, filt.P = np.array(filt.x, dtype=float), np.array(filt.P, dtype=float)
    except FilterProtocolError:
        raise
    except Exception as exc:        # the filter's own failure, named in one line
        raise FilterProtocolError(f"filter {name!r} failed the protocol probe (predict, then update(z, R=R)"
                                  f"{', with mask=' if 'mask' in keywords else ''}): {type(exc).__name__}: {exc}"
                                  ) from None
