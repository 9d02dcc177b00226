"""PNG plots of a run (matplotlib, no display needed): desired vs actual joints, following
errors, torques against their limits, and the TCP path in 3-D."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_trace"]


def plot_trace(trace: dict, path: str | Path, tau_limit: np.ndarray | None = None,
               title: str = "") -> Path:
    """Write a 2×2 figure for a trace read by :func:`controller.trace.read_trace`.

    Args:
        trace: columns of the trace (``t``, ``qd*``, ``q*``, ``tau*``, ``e*``, ``x y z``).
        path: output PNG file.
        tau_limit: (n,) peak joint torques drawn as dashed lines.
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trace["t"]
    n = sum(1 for k in trace if k.startswith("qd") and k[2:].isdigit())
    fig = plt.figure(figsize=(13, 9))
    ax1 = fig.add_subplot(2, 2, 1)
    for i in range(1, n + 1):
        (line,) = ax1.plot(t, np.degrees(trace[f"qd{i}"]), "--", lw=1)
        ax1.plot(t, np.degrees(trace[f"q{i}"]), color=line.get_color(), lw=1, label=f"J{i}")
    ax1.set(title="joints: desired (dashed) vs measured", xlabel="t [s]", ylabel="deg")
    ax1.legend(fontsize=7, ncol=3)
    ax2 = fig.add_subplot(2, 2, 2)
    for i in range(1, n + 1):
        ax2.plot(t, np.degrees(trace[f"e{i}"]), lw=1, label=f"J{i}")
    ax2.set(title="following error", xlabel="t [s]", ylabel="deg")
    ax2.legend(fontsize=7, ncol=3)
    ax3 = fig.add_subplot(2, 2, 3)
    for i in range(1, n + 1):
        (line,) = ax3.plot(t, trace[f"tau{i}"], lw=1, label=f"J{i}")
        if tau_limit is not None:
            for sign in (1, -1):
                ax3.axhline(sign * tau_limit[i - 1], color=line.get_color(), ls=":", lw=0.8)
    ax3.set(title="joint torque (dotted: peak limits)", xlabel="t [s]", ylabel="N·m")
    if "f_n" in trace and np.nanmax(trace["f_n"]) > 0:
        force = ax3.twinx()
        force.plot(t, trace["f_n"], "k", lw=1.2)
        force.set_ylabel("contact force [N] (black)")
    ax3.legend(fontsize=7, ncol=3)
    cell = "clearance_m" in trace
    ax4 = fig.add_subplot(2, 2, 4, projection="3d")
    if cell and np.isfinite(trace["clearance_m"]).any():
        # the path coloured by the clearance to the nearest obstacle (mm)
        sc = ax4.scatter(trace["x"], trace["y"], trace["z"], c=1e3 * trace["clearance_m"],
                         s=2, cmap="viridis")
        fig.colorbar(sc, ax=ax4, shrink=0.6, label="clearance [mm]")
        inset = ax2.twinx()
        inset.plot(t, 1e3 * trace["clearance_m"], "k", lw=1.2)
        inset.set_ylabel("clearance [mm] (black)")
    ax4.plot(trace["x"], trace["y"], trace["z"], lw=1)
    ax4.set(title="TCP path", xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
