"""``slipbench bench``: time synthesis, re-solves, scheduling, the closed loop and compare."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

import slipbench.api as api
from slipbench.cli.common import DEFAULT_CONFIG, ConfigArg, echo
from slipbench.io import json_text, write_text


def _fmt_rate(x: float) -> str:
    return f"{x:.3g}"


def _spaced(n: int) -> str:
    return f"{n:,}".replace(",", " ")


def bench(
    config: ConfigArg = DEFAULT_CONFIG,
    json_path: Annotated[Path, typer.Option("--json", help="Where to write the results.")] = Path(
        "bench.json"
    ),
    repeats: Annotated[int, typer.Option("--repeats", min=1, help="Repetitions per figure.")] = 3,
    smoke: Annotated[
        bool,
        typer.Option(
            "--smoke",
            help="Every section once (one repeat, whatever --repeats) with tiny sizes and the "
            "current kernel cache (seconds, not minutes; no robust synthesis): checks that the "
            "command runs. Its figures are not measurements and its targets are not judged.",
        ),
    ] = False,
) -> None:
    """Benchmark synth, DPP re-solves, scheduling weights, throughput and compare.

    Times are wall-clock seconds (or microseconds, us) on this machine: median [min, max]
    over --repeats. Throughput is robot-steps per second (runs x steps / s).
    """
    report = api.bench(config, repeats, log=lambda s: typer.echo(s, err=True), smoke=smoke)
    res, d = report.figures, report.details
    sizes = d["sizes"]

    def row(label: str, key, unit: str = "s", scale: float = 1.0) -> str:
        """One figure: ``key`` is a spread (``.median``, ``.min``, ``.max``, ``.n``)."""
        return (
            f"  {label:<40} {key.median * scale:>10.4g} {unit:<4} "
            f"[{key.min * scale:.4g}, {key.max * scale:.4g}]  n={key.n}"
        )

    kind = ", a smoke run: tiny sizes, not measurements" if report.smoke else ""
    echo(f"slipbench bench on {config} (median [min, max]{kind})")
    for k in ("compile_s", "solve_s", "certificate_s", "total_s"):
        echo(row(f"synth {k[:-2]}", d["synth"][k]))
    echo(row("synth, cached, whole process", d["synth_cached_process_s"]))
    echo(row("sweep re-solve per design (DPP)", d["sweep"]["resolve_s"]))
    echo(row("sweep solver's own time per design", d["sweep"]["solver_s"]))
    echo(row("sweep re-solve / solver time", d["sweep"]["ratio"], unit="x"))
    echo(row("lambda: LP (42) per gamma", d["lambda"]["lp_us"], unit="us"))
    echo(row("lambda: LP (42) exact, per gamma (x1000)", d["lambda"]["lp_exact_us"], unit="us"))
    echo(row("lambda: multilinear per gamma (x1000)", d["lambda"]["multilinear_us"], unit="us"))
    echo(row("lambda: multilinear, batch of 1", d["lambda"]["multilinear_batch1_us"], unit="us"))
    echo(
        f"  {'lambda_speedup (batch 1000 | batch 1)':<40} {res['lambda_speedup']:>10.4g} x    "
        f"| {d['lambda']['speedup_batch1']:.4g} x"
    )
    echo("  closed-loop robot-steps/s by batch size:")
    sims = res["sim_steps_per_s"]
    batches = sorted({b for table in sims.values() for b in table}, key=int)
    echo("    " + f"{'controller':<20}" + "".join(f"{b:>12}" for b in batches))
    for ctrl, table in sims.items():
        cells = "".join(f"{_fmt_rate(table[b]) if b in table else '-':>12}" for b in batches)
        echo(f"    {ctrl:<20}{cells}")
    clk = d["clock"]
    echo(
        f"  cycles per robot-step by batch size ({clk['mhz']:.0f} MHz x {clk['threads']} "
        f"threads, from {clk['source']}):"
    )
    for ctrl, table in res["sim_cycles_per_step"].items():
        cells = "".join(f"{table[b]:>12.4g}" if b in table else f"{'-':>12}" for b in batches)
        echo(f"    {ctrl:<20}{cells}")
    label = f"compare, {sizes['compare_runs']} runs, non-slow controllers"
    echo(row(label, d["compare_1000_runs_s"]))
    rss = d["compare_100000_runs_peak_rss_mb"]
    big = d["compare_100000_runs_s"]
    label = f"compare, {_spaced(sizes['big_compare_runs'])} runs, no plots"
    echo(f"  {label:<40} {big:>10.4g} s    | peak {rss:.4g} MB")
    first, cached = d["first_compare_s"], d["first_compare_cached_s"]
    engine = d.get("first_compare_engine", "?")
    if sizes["empty_kernel_cache"]:
        label, again = "first compare (empty kernel cache)", f"cached {cached:.4g} s"
    else:
        label, again = "first compare (warm kernel cache: smoke)", "not run again"
    echo(f"  {label:<40} {first:>10.4g} s    | {again} (first ran: {engine})")
    runs, horizons = d["scaling"]["runs"], d["scaling"]["horizons_s"]
    label = f"time ~ runs^a ({runs[0]}..{runs[-1]} runs)"
    echo(
        f"  {label:<40} {res['runs_exponent']:>10.3f}   "
        f"({runs[2]}..{runs[-1]}: {d['scaling']['runs_exponent_large']:.3f})"
    )
    label = f"time ~ horizon^a ({horizons[0]:g}..{horizons[-1]:g} s)"
    echo(f"  {label:<40} {res['horizon_exponent']:>10.3f}")
    k = d["kernel"]
    label = f"kernel, adaptive, {sizes['kernel_runs']} runs [steps/s]"
    echo(row(label, k["compiled_steps_per_s"], unit="/s"))
    echo(row("numpy loop, same [steps/s]", k["numpy_steps_per_s"], unit="/s"))
    echo(f"  {'kernel_speedup':<40} {k['speedup']:>10.4g} x")
    ki = d["kernel_imperfect"]
    echo(row("kernel, every plant imperfection [steps/s]", ki["imperfect_steps_per_s"], unit="/s"))
    echo(f"  {'kernel_imperfect_ratio (ideal/imperfect)':<40} {ki['ratio']:>10.4g} x")
    label = (
        "kernel compile (fresh cache, process)"
        if sizes["empty_kernel_cache"]
        else "kernel load (warm cache: smoke, process)"
    )
    echo(f"  {label:<40} {k['compile_s']:>10.4g} s")
    echo(row("kernel cached load (process)", k["cached_load_s"]))
    echo(row("exported C law per call (double, -O2)", d["export_c"]["c_ns"], unit="ns"))
    echo(row("Python law() per call (batch of 1)", d["export_c"]["python_us"], unit="us"))
    if report.smoke:
        echo("  targets: not judged (smoke run)")
    else:
        echo("  targets:")
        for t in report.targets:
            echo(f"    {t.key:<24} {t.value:>12.4g}  {t.rule:<10} {'met' if t.met else 'MISSED'}")
    write_text(json_path, json_text(report.to_json(), indent=2) + "\n")
    echo(f"wrote {json_path}")
