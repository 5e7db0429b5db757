"""Figures: like the paper's Fig. 1 (the X-Y contour, each axis against its reference), and convergence."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from .metrics import tracking_errors
from .results import write_atomically

if TYPE_CHECKING:
    from .compare import Comparison


#: what the figures like Fig. 1 plot (a custom system without them gets none)
COLUMNS = ("reference.x.position", "reference.y.position", "stage.x.position", "stage.y.position")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def contour_plot(results: pd.DataFrame, path: Path, title: str) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(results["reference.x.position"], results["reference.y.position"], "k--", lw=1, label="reference")
    ax.plot(results["stage.x.position"], results["stage.y.position"], "C0", lw=1.2, label="stage")
    ax.set_xlabel("X position [rad]")
    ax.set_ylabel("Y position [rad]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{title}: contour tracking (Fig. 1(a))")
    ax.legend(loc="upper right")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    write_atomically(path, lambda p: fig.savefig(p, dpi=120, format="png"))
    plt.close(fig)
    return path


def axes_plot(results: pd.DataFrame, path: Path, title: str) -> Path:
    plt = _pyplot()
    errors = tracking_errors(results)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = results["time"]
    for ax, axis in zip(axes[:2], ("x", "y")):
        ax.plot(t, results[f"reference.{axis}.position"], "k--", lw=1, label="reference")
        ax.plot(t, results[f"stage.{axis}.position"], "C0", lw=1.2, label="position")
        ax.set_ylabel(f"{axis.upper()} [rad]")
        ax.legend(loc="upper right")
        ax.grid(True, alpha=0.3)
    axes[2].plot(t, errors["x"], "C1", lw=1, label="e_x")
    axes[2].plot(t, errors["y"], "C2", lw=1, label="e_y")
    axes[2].set_ylabel("tracking error [rad]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper right")
    axes[2].grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: X and Y axes (Fig. 1(b))")
    fig.tight_layout()
    write_atomically(path, lambda p: fig.savefig(p, dpi=120, format="png"))
    plt.close(fig)
    return path


def convergence_plot(comparison: "Comparison", path: Path) -> Path:
    """Max-abs position difference from the monolithic reference against the step, log-log."""
    from .compare import HEADLINE

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 5))
    done = [c for c in comparison.cases if c.status == "complete"]
    top = 3.0 * max((c.errors[s][0] for c in done for s in HEADLINE), default=1.0)
    for k, coupling in enumerate(sorted({c.coupling for c in comparison.cases})):
        runs = sorted((c for c in comparison.cases if c.coupling == coupling), key=lambda c: c.step)
        ok = [c for c in runs if c.status == "complete"]
        for signal, marker in zip(HEADLINE, ("o", "s")):
            ax.loglog([c.step for c in ok], [c.errors[signal][0] for c in ok], f"C{k}-{marker}",
                      label=f"{coupling}: {signal}", mfc="none" if marker == "s" else None)
        failed = [c for c in runs if c.status != "complete"]
        if failed:
            ax.loglog([c.step for c in failed], [top * 1.4 ** k] * len(failed), f"C{k}x", ms=9, ls="none",
                      label=f"{coupling}: diverged or failed")
        for stable in (s for s in comparison.stable_steps if s.coupling == coupling and s.largest_stable):
            ax.axvline(stable.largest_stable, color=f"C{k}", ls=":", lw=1,
                       label=f"{coupling}: largest stable step {stable.largest_stable:.3g} s")
    if done:
        steps = sorted({c.step for c in done})
        anchor = steps[0]
        level = max(c.errors[HEADLINE[0]][0] for c in done if c.step == anchor)
        ax.loglog(steps, [level * s / anchor for s in steps], "k--", lw=1, label="slope 1 (first order)")
    ax.set_xlabel("communication step [s]")
    ax.set_ylabel("max |position - monolithic| [rad]")
    ax.set_title(f"{comparison.scenario.name}: convergence to the monolithic reference\n"
                 f"(up to t = {comparison.trusted_until:.3g} s, the trusted horizon)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    write_atomically(path, lambda p: fig.savefig(p, dpi=120, format="png"))
    plt.close(fig)
    return path
