"""What ``cosim compare`` prints and writes (the table and the figure show the stage positions): the table, ``comparison.csv``, ``comparison.json`` and the
convergence figure."""
from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

from cosim.atomic_files import write_csv, write_json
from cosim.studies.compare import CHECK_LOOSENING, Comparison
from cosim.xy.names import POSITIONS
from cosim.xy.plots import pyplot, save_png


def _fmt(value: float | None, spec: str = ".3e") -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def format_table(comparison: Comparison) -> str:
    """The printed table: positions' errors and orders, the contour metric change, wall time."""
    head = (f"{'coupling':13} {'step':>9} {'status':>20} {'max|dx|':>10} {'max|dy|':>10} {'rms|dx|':>10} "
            f"{'rms|dy|':>10} {'order x':>7} {'order y':>7} {'full max':>10} {'d mean':>10} {'d std':>10} "
            f"{'wall s':>7}")
    lines = [head]
    for c in comparison.cases:
        status = c.status if c.diverged_at is None else f"diverged t={c.diverged_at:.4g}"
        e = [c.errors.get(s, (None, None)) for s in POSITIONS]
        full = max((c.max_abs_full[s] for s in POSITIONS), default=None) if c.max_abs_full else None
        lines.append(
            f"{c.coupling:13} {c.step:9.3g} {status:>20} {_fmt(e[0][0]):>10} {_fmt(e[1][0]):>10} "
            f"{_fmt(e[0][1]):>10} {_fmt(e[1][1]):>10} {_fmt(c.order.get(POSITIONS[0]), '.2f'):>7} "
            f"{_fmt(c.order.get(POSITIONS[1]), '.2f'):>7} {_fmt(full):>10} "
            f"{_fmt(c.metric_deltas.get('contour.mean'), '+.2e'):>10} "
            f"{_fmt(c.metric_deltas.get('contour.std'), '+.2e'):>10} {c.wall_time:7.1f}")
    solver = comparison.reference.details["solver"]
    lines += [
        f"dx, dy: stage positions, co-simulation minus monolithic, up to t = {comparison.trusted_until:.4g} s "
        f"(the trusted horizon: the last point before the reference and its {CHECK_LOOSENING:g}x looser re-solve "
        f"differ by more than {comparison.trust_tolerance:g}); full max: whole run.",
        f"d mean, d std: contour eq. 21 over the whole run, co-simulation minus monolithic.  Reference: "
        f"{solver['method']}, rtol {solver['rtol']:g}, atol {solver['atol']:g}, "
        f"{comparison.reference.wall_time:.1f} s."]
    for s in comparison.stable_steps:
        lines.append(f"largest stable {s.coupling} step: {_fmt(s.largest_stable, '.4g')} "
                     f"(first unstable {_fmt(s.smallest_unstable, '.4g')}, {len(s.probes)} probe runs)")
    return "\n".join(lines)


def to_json(comparison: Comparison) -> dict:
    s = comparison.scenario
    ref = comparison.reference
    return {
        "scenario": str(s.path), "name": s.name, "duration": s.duration,
        "reference": {**ref.details, "wall_time_s": ref.wall_time, "eq21": ref.metrics},
        "trusted_until": comparison.trusted_until, "trust_tolerance": comparison.trust_tolerance,
        "cases": [_finite(asdict(c)) for c in comparison.cases],
        "stable_steps": [asdict(st) for st in comparison.stable_steps],
    }


def _finite(data: dict) -> dict:
    """JSON has no NaN: an order that cannot be computed is left out, not written as NaN."""
    data["order"] = {k: v for k, v in data["order"].items() if math.isfinite(v)}
    return data


def write_comparison(comparison: Comparison, out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    return [write_csv(out_dir / "comparison.csv", comparison.table()),
            write_json(out_dir / "comparison.json", to_json(comparison)),
            convergence_plot(comparison, out_dir / "convergence.png")]


def convergence_plot(comparison: Comparison, path: Path) -> Path:
    """Max-abs position difference from the monolithic reference against the step, log-log."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 5))
    done = [c for c in comparison.cases if c.status == "complete"]
    top = 3.0 * max((c.errors[s][0] for c in done for s in POSITIONS), default=1.0)
    for k, coupling in enumerate(sorted({c.coupling for c in comparison.cases})):
        runs = sorted((c for c in comparison.cases if c.coupling == coupling), key=lambda c: c.step)
        ok = [c for c in runs if c.status == "complete"]
        for signal, marker in zip(POSITIONS, ("o", "s")):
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
        level = max(c.errors[POSITIONS[0]][0] for c in done if c.step == anchor)
        ax.loglog(steps, [level * s / anchor for s in steps], "k--", lw=1, label="slope 1 (first order)")
    ax.set_xlabel("communication step [s]")
    ax.set_ylabel("max |position - monolithic| [rad]")
    ax.set_title(f"{comparison.scenario.name}: convergence to the monolithic reference\n"
                 f"(up to t = {comparison.trusted_until:.3g} s, the trusted horizon)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return save_png(fig, path, dpi=120)
