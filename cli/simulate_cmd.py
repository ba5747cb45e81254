"""``hapnet simulate``: the whole teleoperation loop offline, on a virtual clock."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import click

from hapnet.core.codecs import codec_names, get_codec
from hapnet.errors import HapnetError
from hapnet.plant.environment import ENVIRONMENTS
from hapnet.plant.operator import SCENARIOS
from hapnet.results import to_json
from hapnet.sim.loop import SimConfig, SimRun
from hapnet.sim.report import (
    SimPathResult,
    SimulateReport,
    report,
    run_with_reference,
    sweep,
    sweep_configs,
)

from .errors import K_HELP, command_error
from .options import impedance_option, mm_added_compliance_option, wave_filter_option
from .plotting import save_plot
from .progress import Progress


def _num(value: float | None, fmt: str) -> str:
    """A number, or "-" where there is none (NaN: no contact)."""
    return "-" if value is None or math.isnan(value) else format(value, fmt)


def format_report(rep: SimulateReport) -> str:
    """A run's report as text."""
    lines = [
        f"{rep.codec} k={rep.k} in {rep.env} ({rep.scenario}), {rep.seconds:g} s, "
        f"delay {rep.delay_ms:g} ms, b {rep.b_n_s_per_m:g} N·s/m"
        + (" (faithful: endpoints and wire)" if rep.faithful else ""),
        f"{'path':>10} {'sent':>8} {'CR':>6} {'kbit/s':>8} {'E_in J':>10} {'E_out J':>10} "
        f"{'min margin J':>13} {'late':>5} {'lost':>5}",
    ]
    for name in ("command", "reflection"):
        p: SimPathResult = getattr(rep.paths, name)
        lines.append(
            f"{name:>10} {p.sent:>8} {p.cr:>6.2f} {p.bitrate_bps / 1e3:>8.1f} "
            f"{sum(p.energy_in_j):>10.4g} {sum(p.energy_out_j):>10.4g} "
            f"{min(p.min_margin_j):>13.4g} {p.late:>5} {p.lost:>5}"
        )
    t = rep.transparency
    lines += [
        f"displayed stiffness {_num(t.displayed_stiffness_n_per_m, '.1f')} N/m "
        f"(raw {_num(t.raw_displayed_stiffness_n_per_m, '.1f')}, environment "
        f"{t.env_stiffness_n_per_m:.1f})",
        f"added compliance {_num(t.added_compliance_mm_per_n, '.3f')} mm/N "
        f"(raw {_num(t.raw_added_compliance_mm_per_n, '.3f')})",
        f"force RMS error {t.force_rms_error_n:.3f} N (raw {t.raw_force_rms_error_n:.3f}), "
        f"position RMS error {t.position_rms_error_m * 1e3:.2f} mm "
        f"(raw {t.raw_position_rms_error_m * 1e3:.2f})",
        f"stable {rep.stable}   passive {rep.passive}",
    ]
    return "\n".join(lines)


SWEEP_HEADER = (
    f"{'env':>6} {'codec':>5} {'k':>3} {'kbit/s':>7} {'K_disp N/m':>11} {'K_raw N/m':>10} "
    f"{'K err %':>7} {'+C mm/N':>8} {'F err N':>8} {'x err mm':>8} {'margin J':>9} {'stable':>6}"
)


def format_sweep_row(rep: SimulateReport) -> str:
    """One line of the sweep table."""
    t = rep.transparency
    command, reflection = rep.paths.command, rep.paths.reflection
    kbps = (command.bitrate_bps + reflection.bitrate_bps) / 2e3
    margin = min(command.min_margin_j + reflection.min_margin_j)
    err = t.stiffness_error_vs_raw
    return (
        f"{rep.env:>6} {rep.codec:>5} {rep.k:>3} {kbps:>7.1f} "
        f"{_num(t.displayed_stiffness_n_per_m, '.1f'):>11} "
        f"{_num(t.raw_displayed_stiffness_n_per_m, '.1f'):>10} "
        f"{_num(100 * err, '.1f'):>7} "
        f"{_num(t.added_compliance_mm_per_n, '.3f'):>8} {t.force_rms_error_n:>8.3f} "
        f"{t.position_rms_error_m * 1e3:>8.2f} {margin:>9.3g} {rep.stable!s:>6}"
    )


def _plot(run: SimRun, path: Path) -> None:
    from hapnet.sim.plot import draw_run

    save_plot(lambda plt: draw_run(run, plt), path)


@click.command()
@click.option("--codec", type=click.Choice(codec_names()), default="eds", show_default=True)
@click.option("--k", type=int, default=None, help=K_HELP)
@click.option(
    "--env",
    type=click.Choice(list(ENVIRONMENTS)),
    default="medium",
    show_default=True,
    help="free space, rigid (0 mm/N), medium (4 mm/N) or soft (13 mm/N).",
)
@click.option(
    "--scenario",
    type=click.Choice(list(SCENARIOS)),
    default="probe",
    show_default=True,
    help="What the simulated operator does.",
)
@click.option(
    "--delay-ms",
    type=float,
    default=0.0,
    show_default=True,
    help="One-way network delay per path (plus one tick of transport).",
)
@click.option(
    "--jitter-ms",
    type=float,
    default=0.0,
    show_default=True,
    help="Uniform jitter width per path.",
)
@click.option(
    "--margin-ms",
    type=float,
    default=None,
    help="Playout margin on top of the lowest transit, as the daemons' --margin-ms "
    "[default: the jitter width].",
)
@click.option(
    "--warmup-ms",
    type=float,
    default=None,
    help="Window whose lowest transit fixes the playout offset [default: the daemons' 200 ms "
    "when the link jitters, else 0].",
)
@click.option("--loss", type=float, default=0.0, show_default=True, help="Packet loss probability.")
@click.option("--seconds", type=float, default=10.0, show_default=True, help="Simulated time.")
@impedance_option()
@click.option("--dof", type=int, default=1, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--sweep",
    "do_sweep",
    is_flag=True,
    help="Run the paper's grid: every codec × k in {1,2,4,7,10,15,20} × environment.",
)
@wave_filter_option(
    "Low-pass each received wave (a passive first-order filter) at HZ, as the daemons' "
    "--wave-filter-hz; 0: none."
)
@click.option(
    "--device",
    type=click.Choice(["sim", "sim-measured", "sim-impedance"]),
    default="sim",
    show_default=True,
    help="sim: the plants as wave ports (the HSI solved implicitly); sim-measured: the same "
    "plants behind the device protocol, measured then actuated like hardware; sim-impedance: "
    "sim-measured with the robot commanded by a position set-point its servo holds "
    "(docs/devices.md).",
)
@mm_added_compliance_option()
@click.option(
    "--faithful",
    is_flag=True,
    help="Run two real endpoints (handshake, AEAD, wire) instead of the fast path, which runs "
    "the same receive core and gives the same waves (about half the speed).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option(
    "--plot",
    type=click.Path(path_type=Path),
    default=None,
    help="Draw signals, waves and energy margins to a PNG (needs matplotlib).",
)
def simulate(
    codec: str,
    k: int | None,
    env: str,
    scenario: str,
    delay_ms: float,
    jitter_ms: float,
    margin_ms: float | None,
    warmup_ms: float | None,
    loss: float,
    seconds: float,
    b_n_s_per_m: float,
    dof: int,
    seed: int,
    do_sweep: bool,
    wave_filter_hz: float,
    device: str,
    mm_added_compliance_mm_per_n: float,
    faithful: bool,
    as_json: bool,
    plot: Path | None,
) -> None:
    """Run the closed loop: operator, HSI, waves, codecs, link, TO and environment.

    Deterministic for a given seed and much faster than real time. Transparency is judged
    against the raw (CR 1:1) run of the same scenario, which is run alongside.
    """
    try:
        if k is None:
            k = get_codec(codec).default_k
        base = SimConfig(
            codec=codec,
            k=k,
            env=env,
            scenario=scenario,
            seconds=seconds,
            b_n_s_per_m=b_n_s_per_m,
            dof=dof,
            seed=seed,
            delay_ms=delay_ms,
            jitter_ms=jitter_ms,
            margin_ms=margin_ms,
            warmup_ms=warmup_ms,
            loss=loss,
            device=device,
            wave_filter_hz=wave_filter_hz,
            mm_added_compliance_mm_per_n=mm_added_compliance_mm_per_n,
        )
        if do_sweep:
            _run_sweep(base, as_json, faithful)
            return
        start = time.perf_counter()
        run, raw = run_with_reference(base, faithful)
        wall_s = time.perf_counter() - start
    except HapnetError as exc:
        raise command_error(exc) from exc
    rep = dataclasses.replace(report(run, raw, faithful), wall_s=wall_s)
    if plot is not None:
        _plot(run, plot)
    if as_json:
        click.echo(json.dumps(to_json(rep)))
    else:
        click.echo(format_report(rep))
        runs = 1 if codec == "raw" else 2
        click.echo(
            f"simulated {runs} × {seconds:g} s in {wall_s:.2f} s "
            f"({runs * seconds / wall_s:.1f}× real time)"
        )


def _run_sweep(base: SimConfig, as_json: bool, faithful: bool) -> None:
    bar = Progress(sum(1 for _ in sweep_configs(base)), "runs")
    try:
        rows = sweep(base, lambda done, total: bar(1), faithful)
    finally:
        bar.close()
    if as_json:
        click.echo(json.dumps(to_json(rows)))
        return
    click.echo(SWEEP_HEADER)
    for row in rows.rows:
        click.echo(format_sweep_row(row))
