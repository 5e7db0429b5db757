"""The paper reproduction report: every shipped paper scenario, co-simulated and monolithic, on one page.

``cosim report`` runs each ``scenarios/paper*.yaml`` as a co-simulation (its
own step and coupling) and as the monolithic model, and then a few variants
of the circle scenario with the monolithic model.  It writes ``report.md``
with the eq. 21 table beside the paper's values, the figures like Fig. 1 of
each scenario, and the list of the paper's ambiguities with what each
reading does to the numbers.  Every number on the page comes from this run.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from cosim.atomic_files import write_atomically
from cosim.errors import CosimError
from cosim.models.signals import Constant
from cosim.processes.executor import Backend, Report, default_workers, run_cases
from cosim.processes.local_pool import LocalPool
from cosim.processes.stop_signals import StopSignals
from cosim.runs.run_files import write_results
from cosim.runs.run_result import RunResult
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import Scenario, with_overrides, with_stage_parameters
from cosim.studies.compare import (
    CHECK_LOOSENING,
    DEFAULT_TRUST_TOLERANCE,
    cosimulation_job,
    reference_from,
    reference_jobs,
    results_of,
)
from cosim.studies.sweep_table import check_cases
from cosim.xy import metrics, monolithic

PAPER_SCENARIOS = "paper*.yaml"
#: The scenario the variants and the ambiguity list start from.
BASELINE = "paper_circle"


@dataclass
class ScenarioRuns:
    scenario: Scenario
    cosim: RunResult
    mono: RunResult
    #: the monolithic model again with 100x looser tolerances: how far eq. 21 is reproducible at all
    check: RunResult
    trusted_until: float


@dataclass(frozen=True)
class Variant:
    """A reading of the paper that no shipped file spells out, made from the baseline scenario."""

    key: str
    label: str
    short: str
    change: Callable[[Scenario], Scenario]


def _both_axes(values: dict[str, float]) -> dict[str, float]:
    return {f"{axis}.{name}": value for axis in ("x", "y") for name, value in values.items()}


VARIANTS = (
    Variant("smooth_sgn", "sgn(v) smoothed to tanh(v / 1e-3)", "smoothed",
            lambda s: with_stage_parameters(s, _both_axes({"sgn_epsilon": 1e-3}))),
    Variant("no_disturbance", "no disturbance (T_L = 0)", "T_L = 0",
            lambda s: s.with_xy(disturbances={a: Constant(0.0) for a in s.xy.disturbances})),
    Variant("fs_above_fc", "Fs and Fc exchanged (Fs = 0.15 > Fc = 0.09)", "exchanged",
            lambda s: with_stage_parameters(s, _both_axes({"Fs": 0.15, "Fc": 0.09}))),
)


def _pair(m: dict | None, key: str) -> str:
    return "-" if m is None else f"{m[key]['mean']:.4f} / {m[key]['std']:.4f}"


def _row(label: str, m: dict | None, result: RunResult | None = None) -> str:
    if result is not None and result.status != "complete":
        label += f" **partial: {result.reason}**"
    return f"| {label} | " + " | ".join(_pair(m, k) for k in metrics.INDEXES) + " |"


def _max_delta(a: dict | None, b: dict | None) -> float:
    """The largest change of any eq. 21 index that both hold."""
    if a is None or b is None:
        return float("nan")
    return max(abs(a[k][s] - b[k][s]) for k in metrics.INDEXES if k in a and k in b for s in ("mean", "std"))


def _effect(name_a: str, a: dict | None, name_b: str, b: dict | None) -> str:
    """The contour index under two readings, as a sentence fragment."""
    if a is None or b is None:
        return f"(no eq. 21 values to compare for {name_a if a is None else name_b})"
    c = "contour"
    change = _max_delta({c: a[c]}, {c: b[c]})
    note = " (no change at this precision)" if change < 5e-5 else ""
    return (f"Contour mean / std {a[c]['mean']:.4f} / {a[c]['std']:.4f} ({name_a}) -> "
            f"{b[c]['mean']:.4f} / {b[c]['std']:.4f} ({name_b}){note}")


def render(runs: list[ScenarioRuns], variant_runs: dict[str, RunResult], variant_labels: dict[str, str],
           settings: monolithic.SolverSettings) -> str:
    paper = {k: {"mean": v[0], "std": v[1]} for k, v in metrics.PAPER.items()}
    by_name = {r.scenario.name: r for r in runs}
    variants = {k: r.metrics for k, r in variant_runs.items() if r.status == "complete"}
    lines = ["# Reproducing *Adaptive Fuzzy Control for Linear Motion Stage*, section 4", "",
             "Written by `cosim report` from the runs it made; every number below comes from them.", "",
             "## eq. 21: mean / standard deviation of the tracking error", "",
             "| run | X axis | Y axis | contour |", "|---|---|---|---|", _row("**the paper (reported)**", paper)]
    for r in runs:
        s = r.scenario
        lines.append(_row(f"`{s.name}` co-simulation ({s.coupling}, {s.step:g} s)", r.cosim.metrics, r.cosim))
        lines.append(_row(f"`{s.name}` monolithic", r.mono.metrics))
    for key, result in variant_runs.items():
        label = f"`{BASELINE}`, {variant_labels[key]} (monolithic)"
        lines.append(_row(label, result.metrics, result))
    lines += ["", "Each scenario's reading of the paper:", ""]
    lines += [f"- `{r.scenario.name}`: {r.scenario.description}" for r in runs]
    lines += ["", "## How far the numbers can be trusted", "",
              "| scenario | co-simulation vs monolithic, largest eq. 21 change | monolithic vs its 100x looser "
              "re-solve | trusted horizon |", "|---|---|---|---|"]
    for r in runs:
        lines.append(f"| `{r.scenario.name}` | {_max_delta(r.cosim.metrics, r.mono.metrics):.1e} | "
                     f"{_max_delta(r.mono.metrics, r.check.metrics):.1e} | {r.trusted_until:.3g} s |")
    check = settings.loosened(CHECK_LOOSENING)
    lines += ["", f"The trusted horizon is the last point before two solutions of the same monolithic model "
              f"(rtol {settings.rtol:g} and {check.rtol:g}) first differ by more than {DEFAULT_TRUST_TOLERANCE:g} rad "
              "in position. The adaptive loop bursts: at times "
              "it amplifies any perturbation, round-off included, by orders of magnitude within tens of "
              "milliseconds. Trajectories after the horizon, and so the last digits of eq. 21 over 10 s, "
              "depend on round-off. The third column is the size of that effect on eq. 21; the second adds the "
              "coupling error of the co-simulation.", ""]
    lines += ["## Where the paper is ambiguous or inconsistent, and what each reading does", ""]
    lines += _ambiguities(by_name, variants)
    lines += ["", "## Figures (as Fig. 1), from the co-simulation runs", ""]
    for r in runs:
        name = r.scenario.name
        lines += [f"### `{name}`", "", f"![{name} contour]({name}/cosim/contour.png) "
                  f"![{name} axes]({name}/cosim/axes.png)", "",
                  f"Files: [`{name}/cosim/`]({name}/cosim/) and [`{name}/monolithic/`]({name}/monolithic/).", ""]
    return "\n".join(lines) + "\n"


def _ambiguities(by_name: dict[str, ScenarioRuns], variants: dict[str, dict]) -> list[str]:
    base = by_name.get(BASELINE)
    if base is None:
        return [f"(needs the `{BASELINE}` scenario)"]
    m = base.mono.metrics
    items = []

    def item(title: str, text: str) -> None:
        items.append(f"{len(items) + 1}. **{title}** {text}")

    def against(name: str) -> str:
        return _effect("printed", m, name, by_name[name].mono.metrics) if name in by_name else f"(`{name}` not run)"

    item("Gains.", "Section 4 prints `k1 = 1, k2 = 10` for `A = [[0, 1], [-k2, -k1]]`; section 3 defines "
         "`k = (k_n, ..., k_1)`, which read literally exchanges them (`paper_circle_gains_swapped`). "
         + against("paper_circle_gains_swapped") + ". Only the exchanged reading comes near the paper's values, "
         "and near its description (errors small after 1-2 s).")
    item("Fuzzy inputs.", "Section 4 names the membership functions of the state `x_i`; Wang's controller may "
         "also be fed the error `(e, e')` (`paper_circle_error_inputs`). " + against("paper_circle_error_inputs") + ".")
    if "paper" in by_name:
        item("References.", "Section 4 describes and plots the circle `X = R cos(phi)`, `Y = R sin(phi)` but "
             "prints `X(t) = Y(t) = sin(t)` (`paper`, a line). "
             + _effect("circle", m, "sin(t) on both axes", by_name["paper"].mono.metrics) + ".")
    half, fifth = base.scenario.duration / 2, base.scenario.duration / 5
    item("Horizon and samples.", f"Neither the duration nor the sample count of eq. 21 is given. Over the first "
         f"{half:g} s instead of {2 * half:g} s: "
         + _effect(f"{2 * half:g} s", m, f"{half:g} s", metrics.eq21_or_none(base.mono.results, end=half))
         + f"; leaving out the first {fifth:g} s (the paper describes a transient of about 2 s): "
         + _effect("from 0 s", m, f"from {fifth:g} s", metrics.eq21_or_none(base.mono.results, start=fifth)) + ".")
    labels = {v.key: v.short for v in VARIANTS}
    for key, title, text in (
            ("no_disturbance", "\"The external disturbance is set to 10\".",
             "Read as a constant load torque `T_L = 10 N m` on both axes from `t = 0`. Without it:"),
            ("fs_above_fc", "Table 1's friction.", "`Fs = 0.09 < Fc = 0.15` puts static friction below Coulomb "
             "friction, the reverse of the usual Stribeck curve; kept as printed. Exchanged:"),
            ("smooth_sgn", "`sgn(0)`.", "The sharp sign function is kept (the monolithic model locates every "
             "reversal and stick). Smoothed to `tanh(v / 1e-3)`:")):
        if key in variants:
            item(title, f"{text} {_effect('as chosen', m, labels[key], variants[key])}.")
        elif key in labels:
            item(title, f"{text} (this variant's run did not complete; see the table).")
    item("Figure 1.", "Its caption names a computed-torque controller and panels (a) and (b), while the text "
         "describes the adaptive fuzzy controller and refers to a panel (c); the figures here are the adaptive "
         "fuzzy controller's.")
    item("Units.", "Table 1 gives the friction in N and m/s and the rest in N m and rad, and names the torque "
         "constant `K_ac` and `K_v`; one coordinate per axis is used, with friction as a torque and "
         "`Kt = 0.96 N m/A` on both axes.")
    return items


def report_size(scenario_dir: Path) -> int:
    """How many runs ``write_report`` makes (for the progress bar)."""
    paths = sorted(Path(scenario_dir).glob(PAPER_SCENARIOS))
    return 3 * len(paths) + (len(VARIANTS) if any(p.stem == BASELINE for p in paths) else 0)


def write_report(out_dir: Path, scenario_dir: Path, fmu_dir: Path | None = None,
                 settings: monolithic.SolverSettings = monolithic.SolverSettings(), duration: float | None = None,
                 log: Callable[[str], None] = lambda _: None, backend: Backend | None = None,
                 report: Report = lambda _: None) -> Path:
    """Every run of the page (each scenario co-simulated, its monolithic reference twice, the variants) as
    independent cases on ``backend`` (default: a local pool of the usable cores); the page once all are done."""
    out_dir = Path(out_dir)
    paths = sorted(Path(scenario_dir).glob(PAPER_SCENARIOS))
    if not paths:
        raise CosimError(f"{scenario_dir}: no {PAPER_SCENARIOS} scenario files")
    scenarios = [with_overrides(load_scenario(path), duration=duration) for path in paths]
    check_cases(scenarios, fmu_dir, monolithic=False)
    jobs, per_scenario = [], []
    for scenario in scenarios:
        mine = [cosimulation_job(scenario, fmu_dir, f"{scenario.name} co-simulation"),
                *reference_jobs(scenario, settings)]
        per_scenario.append(mine)
        jobs += mine
    base = next((s for s in scenarios if s.name == BASELINE), None)
    variant_jobs = {} if base is None else {
        v.key: reference_jobs(v.change(base), settings)[0] for v in VARIANTS}
    for key, job in variant_jobs.items():
        variant_jobs[key] = dataclasses.replace(job, key=f"{BASELINE} {key} monolithic")
    jobs += variant_jobs.values()
    log(f"{len(scenarios)} scenarios co-simulated and monolithic, {len(variant_jobs)} variants: {len(jobs)} runs ...")
    with StopSignals() as stops:
        results = results_of(run_cases(jobs, backend or LocalPool(default_workers()), stops, report), stops)
    runs = []
    for scenario, (cosim, mono, check) in zip(scenarios, per_scenario):
        reference = reference_from(scenario, [results[mono.key], results[check.key]], DEFAULT_TRUST_TOLERANCE)
        runs.append(ScenarioRuns(scenario, results[cosim.key], reference.result, reference.check,
                                 reference.trusted_until))
        if runs[-1].cosim.status != "complete":
            log(f"{scenario.name}: co-simulation is PARTIAL: {runs[-1].cosim.reason}")
    variants = {key: results[job.key] for key, job in variant_jobs.items()}
    text = render(runs, variants, {v.key: v.label for v in VARIANTS}, settings)
    for r in runs:                       # every run is done: only now is anything written
        write_results(r.cosim, out_dir / r.scenario.name / "cosim")
        write_results(r.mono, out_dir / r.scenario.name / "monolithic")
    return write_atomically(out_dir / "report.md", lambda p: p.write_text(text, encoding="utf-8"))
