"""Matplotlib helpers: the relative trajectory of 000 Figs. 4-6 (top panels) and a robot's path in the room.

The functions draw on a given ``Axes`` (or make a new ``matplotlib.figure.Figure`` without pyplot, so no global
figure state is touched) and return the ``Axes``.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .chain import ChainScenario
from .errors import ScenarioError
from .indoor import RobotScenario
from .vehicles import VehicleScenario

ARROW_LENGTH = 0.8
"""Length of the heading arrows of :func:`plot_relative_trajectory` [m]."""


def _axes(ax: Axes | None, figsize) -> Axes:
    if ax is not None:
        return ax
    return Figure(figsize=figsize, layout="constrained").add_subplot()


def _labelled(ax: Axes, xlabel: str, ylabel: str, title: str, legend_loc: str = "best", grid: bool = True) -> Axes:
    """How every scenario plot ends: axis labels, title, a light grid (``grid``) and a small legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if grid:
        ax.grid(True, alpha=0.3)
    ax.legend(loc=legend_loc, fontsize="small")
    return ax


def _arrow_steps(n: int, n_arrows: int) -> np.ndarray:
    if n_arrows < 1:
        raise ScenarioError(f"n_arrows must be >= 1, got {n_arrows!r}")
    return np.unique(np.linspace(0, n - 1, min(n, n_arrows)).round().astype(int))


def plot_relative_trajectory(sc: VehicleScenario, ax: Axes | None = None, n_arrows: int = 12) -> Axes:
    """Target trajectory in the ego frame with heading arrows, as the top panels of 000 Figs. 4-6.

    Blue: the path of TX1 and TX2 (x1j, y1j) in the ego frame; red arrows: the target's instantaneous heading
    (forward direction (−sin ψ, cos ψ)) at ``n_arrows`` evenly spaced steps, drawn from the rear-centre; black
    squares: the ego receivers RX1 = (0, 0) and RX2 = (L, 0). The ego's forward direction is up; the axes are
    not to equal scale (the platoon spans 18 m forward and 1.6 m across).
    """
    ax = _axes(ax, (5.0, 5.0))
    tx = sc.tx
    ax.plot(tx[:, 0, 0], tx[:, 0, 1], color="tab:blue", lw=1.5, label="TX1 (x11, y11)")
    ax.plot(tx[:, 1, 0], tx[:, 1, 1], color="tab:blue", lw=1.0, ls="--", label="TX2 (x12, y12)")
    k = _arrow_steps(sc.n_steps, n_arrows)
    mid = 0.5 * (tx[k, 0] + tx[k, 1])
    psi = sc.relative_heading[k]
    length = ARROW_LENGTH
    u, v = -np.sin(psi) * length, np.cos(psi) * length
    ax.quiver(mid[:, 0], mid[:, 1], u, v, color="tab:red", angles="xy", scale_units="xy", scale=1.0, width=0.006,
              label="target heading")
    ax.plot(sc.rx[:, 0], sc.rx[:, 1], "ks", ms=6, label="ego RX1, RX2")
    # quiver does not enter the data limits: include the arrow tips, the tracks and the receivers explicitly
    xs = np.concatenate([tx[..., 0].ravel(), mid[:, 0] + u, sc.rx[:, 0]])
    ys = np.concatenate([tx[..., 1].ravel(), mid[:, 1] + v, sc.rx[:, 1]])
    pad = 0.5
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    return _labelled(ax, "x (ego frame, towards RX2) [m]", "y (ego frame, forward) [m]",
                     f"{sc.name}: target relative to ego")


def plot_robot_path(sc: RobotScenario, ax: Axes | None = None, n_arrows: int = 12) -> Axes:
    """Top view of the room with the receiver's path, heading arrows and the LED.

    The path is coloured by height when the height varies (the 3-D variant).
    """
    ax = _axes(ax, (5.5, 5.0))
    wx, wy = float(sc.room[0]), float(sc.room[1])
    ax.add_patch(Rectangle((-wx / 2, -wy / 2), wx, wy, fill=False, ec="k", lw=1.5))
    p = sc.receiver
    z = p[:, 2]
    if np.ptp(z) > 0:
        points = ax.scatter(p[:, 0], p[:, 1], c=z, s=2, cmap="viridis")
        ax.figure.colorbar(points, ax=ax, label="receiver height [m]")
    else:
        ax.plot(p[:, 0], p[:, 1], color="tab:blue", lw=1.5, label=f"receiver path (z = {z[0]:.2f} m)")
    k = _arrow_steps(sc.n_steps, n_arrows)
    ax.quiver(p[k, 0], p[k, 1], np.cos(sc.heading[k]), np.sin(sc.heading[k]), color="tab:red", angles="xy",
              scale=12.0, width=0.006, label="heading")
    ax.plot([sc.led[0]], [sc.led[1]], marker="*", color="orange", ms=14, ls="none",
            label=f"LED at z = {sc.led[2]:.1f} m")
    ax.set_xlim(-wx / 2 - 0.2, wx / 2 + 0.2)
    ax.set_ylim(-wy / 2 - 0.2, wy / 2 + 0.2)
    ax.set_aspect("equal")
    return _labelled(ax, "x [m]", "y [m]", f"{sc.name}: receiver path in the {wx:g} × {wy:g} × "
                     f"{float(sc.room[2]):g} m room", legend_loc="upper left")


def plot_chain(sc: ChainScenario, ax: Axes | None = None) -> Axes:
    """A platoon chain: each vehicle's rear-axle position along the road relative to the tail's, over time."""
    ax = _axes(ax, (6.0, 4.0))
    for j in range(sc.n_vehicles):
        ax.plot(sc.t, sc.poses[j, :, 0] - sc.poses[-1, :, 0], lw=1.5,
                label="leader" if j == 0 else ("tail" if j == sc.n_vehicles - 1 else f"vehicle {j}"))
    return _labelled(ax, "t [s]", "X − X_tail (rear axles, along the road) [m]", f"{sc.name}: {sc.n_vehicles} vehicles",
                     grid=False)


def plot_scenario(sc: VehicleScenario | RobotScenario | ChainScenario, ax: Axes | None = None,
                  n_arrows: int = 12) -> Axes:
    """:func:`plot_relative_trajectory` for a vehicle scenario, :func:`plot_robot_path` for a robot,
    :func:`plot_chain` for a platoon chain."""
    if isinstance(sc, ChainScenario):
        return plot_chain(sc, ax)
    if isinstance(sc, VehicleScenario):
        return plot_relative_trajectory(sc, ax, n_arrows)
    if isinstance(sc, RobotScenario):
        return plot_robot_path(sc, ax, n_arrows)
    raise ScenarioError(f"sc must be a VehicleScenario or RobotScenario, got {type(sc).__name__}")
