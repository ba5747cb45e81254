"""``hapnet replay``: read one or both sides' MCAP logs of a run back."""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Callable
from pathlib import Path

import click

from hapnet.aio.resend import log_link_params, logged_frames, resend
from hapnet.config import parse_address
from hapnet.errors import HapnetError
from hapnet.keys import load_key_file
from hapnet.record.reader import LogData, read_log
from hapnet.record.recode import RecodedPath, RecodeResult, parse_recode, recode
from hapnet.record.report import PathEndToEnd, ReplayReport, SideReport, run_report
from hapnet.results import Percentiles, Spread, to_json

from .errors import command_error
from .plotting import save_plot
from .summary_text import format_summaries

_PROGRESS_BYTES = 4 << 20
"""Files at least this large show a progress bar while they are read."""


def _read(path: Path) -> LogData:
    size = path.stat().st_size
    if size < _PROGRESS_BYTES:
        log = read_log(path)
    else:
        with click.progressbar(length=size, label=f"reading {path.name}", file=sys.stderr) as bar:
            log = read_log(path, progress=bar.update)
    if log.warning:
        click.echo(f"warning: {log.warning}", err=True)
    return log


def _num(value: float | None, fmt: str) -> str:
    return "-" if value is None or value != value else format(value, fmt)


def _triple(p: Percentiles, fmt: str) -> str:
    return "/".join(_num(q, fmt) for q in (p.p50, p.p99, p.max))


def format_paths(report: ReplayReport) -> str:
    """The end-to-end table of both paths (two logs)."""
    rows: list[tuple[str, Callable[[PathEndToEnd], object]]] = [
        ("from -> to", lambda p: f"{p.sender} -> {p.receiver}"),
        ("sent", lambda p: p.sent),
        ("delivered", lambda p: p.delivered),
        ("lost", lambda p: p.lost),
        ("sent before receiver started", lambda p: p.sent_before_receiver_started),
        ("sent after receiver stopped", lambda p: p.sent_after_receiver_stopped),
        ("transit ms p50/p99/max", lambda p: _triple(p.transit_ms, ".3f")),
        ("energy claims altered", lambda p: p.energy_claims_altered),
        ("min margin J (E_in − E_out)", lambda p: f"{min(p.min_margin_j):.4g}"),
        ("final margin J", lambda p: f"{min(p.final_margin_j):.4g}"),
        ("passive", lambda p: _passive(p.passive)),
    ]
    names = list(report.paths)
    lines = [f"{'end to end':30}" + "".join(f"{n:>26}" for n in names)]
    for label, get in rows:
        lines.append(f"{label:30}" + "".join(f"{get(report.paths[n])!s:>26}" for n in names))
    return "\n".join(lines)


def format_report(report: ReplayReport) -> str:
    """The replay report as text: the sides as in the daemons' summaries, then the paths."""
    sides = report.sides
    extra: list[tuple[str, Callable[[SideReport], object]]] = [
        ("complete file", lambda s: s.complete),
        ("log MB per minute", lambda s: f"{s.log.bytes_per_minute / 1e6:.2f}"),
        ("log records dropped", lambda s: s.log.dropped),
        ("tx kbit/s per second min/max", lambda s: _rate_range(s.tx.bitrate_per_second_bps)),
        ("rx kbit/s per second min/max", lambda s: _rate_range(s.rx.bitrate_per_second_bps)),
        ("passive (both ledgers)", lambda s: _passive(s.passive)),
    ]
    text = [format_summaries(sides)]
    names = list(sides)
    for label, get in extra:
        text.append(f"{label:30}" + "".join(f"{get(sides[n])!s:>22}" for n in names))
    if report.paths:
        text += ["", format_paths(report)]
    if report.passive is None:
        text += ["", "passivity: unknown: no logged margin is negative, but the log dropped "
                     "records (those ticks are missing)"]  # fmt: skip
    else:
        verdict = "PASSIVE" if report.passive else "NOT PASSIVE"
        text += ["", f"passivity: {verdict} at every logged tick"]
    return "\n".join(text)


def _passive(verdict: bool | None) -> str:
    return "unknown" if verdict is None else str(verdict)


def _rate_range(spread: Spread | None) -> str:
    if spread is None:
        return "-"
    return f"{spread.min / 1e3:.1f}/{spread.max / 1e3:.1f}"


def format_recode(result: RecodeResult) -> str:
    """Logged codec and recoded codec side by side."""
    a, b = result.logged, result.recoded
    rows: list[tuple[str, Callable[[RecodedPath], object]]] = [
        ("codec", lambda r: f"{r.codec} k={r.k}"),
        ("CR", lambda r: f"{r.cr:.2f}"),
        ("frames", lambda r: r.frames),
        ("kbit/s (IPv4/UDP incl.)", lambda r: f"{r.bitrate_bps / 1e3:.1f}"),
        ("RMS error (√W)", lambda r: f"{r.rms_error:.4g}"),
        ("max |error| (√W)", lambda r: f"{r.max_abs_error:.4g}"),
        ("E_in J", lambda r: f"{sum(r.energy_in_j):.4g}"),
        ("E_out J", lambda r: f"{sum(r.energy_out_j):.4g}"),
        ("min margin J", lambda r: f"{min(r.min_margin_j):.4g}"),
        ("samples enforced", lambda r: r.samples_enforced),
    ]
    check = result.reproduces_log
    lines = [
        f"{result.role} outgoing wave, {result.samples} samples, offline (ideal channel)",
        f"{'':26}{'logged':>16}{'recoded':>16}",
    ]
    for label, get in rows:
        lines.append(f"{label:26}{get(a)!s:>16}{get(b)!s:>16}")
    lines.append(
        f"re-encoding reproduces the log: {check.identical}/{check.frames_logged} frames "
        f"identical ({check.frames_recomputed} recomputed"
        + (f", {check.unsent} not sent after a stall" if check.unsent else "")
        + ")"
    )
    return "\n".join(lines)


def _plot(logs: list[LogData], path: Path) -> None:
    from hapnet.record.plot import draw_logs

    save_plot(lambda plt: draw_logs(logs, plt), path)
    click.echo(f"wrote {path}", err=True)


@click.command()
@click.argument(
    "logs", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option(
    "--plot",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Draw signals, waves, energy margins and bit rate to a PNG (needs matplotlib).",
)
@click.option(
    "--recode",
    "recode_spec",
    default=None,
    metavar="CODEC:k=K",
    help="Run each log's outgoing waves through another codec offline and compare.",
)
@click.option(
    "--send",
    default=None,
    metavar="HOST:PORT",
    help="Send the (first) log's frames again to a running peer at HOST:PORT, with their original "
    "timing, in a new session: an operator's log starts the handshake; a teleoperator's log waits "
    "on --listen for a HELLO from HOST:PORT (the operator). Needs --key-file, and a peer "
    "started with --accept-resent (the new session replaces its live one). Exit 1 unless "
    "the peer acknowledged every frame.",
)
@click.option("--key-file", default=None, help="--send: the link's pre-shared key (mode 600).")
@click.option(
    "--listen",
    default="0.0.0.0:0",
    show_default=True,
    help="--send: HOST:PORT to send from (a teleoperator's log: where the operator's --peer is).",
)
@click.option(
    "--speed",
    type=float,
    default=1.0,
    show_default=True,
    help="--send time scale (2: twice as fast).",
)
def replay(
    logs: tuple[Path, ...],
    as_json: bool,
    plot: Path | None,
    recode_spec: str | None,
    send: str | None,
    key_file: str | None,
    listen: str,
    speed: float,
) -> None:
    """Report on one log, or on the operator's and teleoperator's logs of one run (both paths
    end to end): packets, statuses, bit rates, CR, energy margins and the passivity verdict, late
    and lost packets, RTT and tick lateness. A truncated file (a SIGKILL) is read as far as it
    goes, with a warning.
    """
    if len(logs) > 2:
        raise click.UsageError("give one log, or the two logs (operator, teleoperator) of a run")
    if not 0 < speed <= 1000:
        raise click.BadParameter(f"{speed} is out of range; allowed: more than 0, up to 1000")
    if send and key_file is None:
        raise click.UsageError("--send needs --key-file: the peer only accepts a fresh session")
    try:
        target = parse_address("send", send) if send else None
        source = parse_address("listen", listen)
        key = load_key_file(key_file) if key_file else b""
        codec_k = parse_recode(recode_spec) if recode_spec else None
        data = [_read(path) for path in logs]
        recoded = tuple(recode(log, *codec_k) for log in data) if codec_k else ()
        report = dataclasses.replace(run_report(data), recode=recoded)
    except HapnetError as exc:
        raise command_error(exc) from exc
    except ValueError as exc:
        raise click.ClickException(str(exc)) from exc
    if as_json:
        click.echo(json.dumps(to_json(report)))
    else:
        click.echo(format_report(report))
        for result in recoded:
            click.echo("\n" + format_recode(result))
    if plot is not None:
        _plot(data, plot)
    if target is not None:
        _send(data[0], key, target, source, speed)


def _send(
    log: LogData, key: bytes, target: tuple[str, int], listen: tuple[str, int], speed: float
) -> None:
    try:
        frames = logged_frames(log)
        params = log_link_params(log)
        click.echo(f"handshake with {target[0]}:{target[1]} as the {log.role}", err=True)
        result = resend(frames, log.role, params, key, target, listen, speed)
    except (HapnetError, OSError) as exc:
        raise click.ClickException(f"--send: {exc}") from exc
    click.echo(
        f"session {result['session_id']:#010x} after {result['handshake_ms']:.1f} ms; "
        f"sent {result['sent']} frames, all acknowledged; lateness µs p50 "
        f"{result['lateness_us_p50']:.0f}, "
        f"max {result['lateness_us_max']:.0f}; send errors {result['send_errors']}",
        err=True,
    )
