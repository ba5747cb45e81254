"""``hapnet operator``, ``hapnet teleoperator``, ``hapnet loopback`` and ``hapnet keygen``."""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from hapnet.aio.notify import Notifier
from hapnet.aio.realtime import DEFAULT_PRIORITY, MODES, RealtimeRefusedError, RealtimeState
from hapnet.aio.resolver import PeerResolver, literal_address
from hapnet.aio.run import hold_stop_signals, release_stop_signals, run, serve
from hapnet.aio.service import (
    CLOCK_OFFSET_NS,
    ResolveError,
    Service,
    attach_log,
    describe_os_error,
    resolve,
)
from hapnet.aio.tickloop import TickLoop
from hapnet.config import DaemonConfig, load_config, parse_address
from hapnet.core.codecs import codec_names, get_codec
from hapnet.devices.registry import open_device
from hapnet.devices.sides import SIMULATED_AS_WAVE_PORT, measured_side
from hapnet.devices.sim import SimulatedHand, SimulatedImpedanceRobot, SimulatedRobot
from hapnet.endpoint import Endpoint, WavePort
from hapnet.errors import HapnetError
from hapnet.health import health
from hapnet.keys import LOOPBACK_KEY, generate_key_file, load_key_file
from hapnet.plant import environment, make_intent
from hapnet.plant.environment import ENVIRONMENTS
from hapnet.plant.operator import SCENARIOS
from hapnet.plant.tick import TickHsiArm, TickTeleoperator
from hapnet.record.sink import unique_paths
from hapnet.results import to_json
from hapnet.summary import DaemonSummary, LoopbackSummary

from .errors import K_HELP, command_error
from .summary_text import format_summaries

F = Callable[..., Any]


def _renamed(old: str, new: str) -> Callable[[click.Context, click.Parameter, Any], None]:
    """A flag that was renamed: using it is a usage error naming the new one."""

    def refuse(ctx: click.Context, param: click.Parameter, value: Any) -> None:
        if value is not None:
            raise click.UsageError(f"{old} was renamed {new} (it is the playout margin)", ctx)

    return refuse


def _common(command: F) -> F:
    """Options shared by both daemons (and loopback)."""
    options = [
        click.option(
            "--codec",
            type=click.Choice(codec_names()),
            default=None,
            help="Codec on both paths [eds].",
        ),
        click.option("--k", type=int, default=None, help=K_HELP),
        click.option(
            "--margin-ms",
            type=float,
            default=None,
            help="Playout margin over the lowest observed transit, for jitter [5].",
        ),
        click.option(
            "--delay-ms",
            "renamed_delay_ms",
            type=float,
            default=None,
            hidden=True,
            callback=_renamed("--delay-ms", "--margin-ms"),
            expose_value=False,
        ),
        click.option("--b", type=float, default=None, help="Wave impedance, N·s/m [40]."),
        click.option("--dof", type=int, default=None, help="Degrees of freedom [1]."),
        click.option(
            "--seconds",
            type=float,
            default=None,
            help="How long to run [until SIGINT/SIGTERM; loopback: 10].",
        ),
        click.option("--json", "as_json", is_flag=True, help="Print the exit summary as JSON."),
        click.option(
            "--realtime",
            type=click.Choice(MODES),
            default=None,
            help="The tick thread's scheduling: auto asks for SCHED_FIFO and locked memory and "
            "says in the summary what it got; on exits if refused; off asks for nothing [auto].",
        ),
        click.option(
            "--rt-priority",
            type=click.IntRange(1, 99),
            default=None,
            help=f"SCHED_FIFO priority of the tick thread [{DEFAULT_PRIORITY}].",
        ),
        click.option(
            "--cpu",
            type=click.IntRange(min=0),
            default=None,
            metavar="N",
            help="Pin the tick thread to CPU N (best one isolated: see deploy/README.md).",
        ),
        click.option(
            "--spin-us",
            type=click.IntRange(min=0),
            default=None,
            metavar="US",
            help="Spin the last US µs before each deadline instead of sleeping: removes the "
            "wake-up latency for that share of a core; at most 60 % of the period "
            "(docs/timing.md) [0].",
        ),
        click.option(
            "--device",
            default=None,
            metavar="NAME|MODULE:FACTORY",
            help="The device: sim (the simulated plant), sim-measured (the same, measured then "
            "actuated like hardware), sim-impedance (the same robot commanded by a position "
            "set-point its own servo holds), mujoco:SCENE or mujoco-impedance:SCENE (the "
            "teleoperator's robot and environment in MuJoCo: rigid, medium, soft, table or an "
            "XML file; pip install 'hapnet[mujoco]'), an installed device's name, or "
            "MODULE:FACTORY (docs/devices.md) [sim].",
        ),
        click.option(
            "--max-force-n",
            type=float,
            default=None,
            help="A measured device's force limit, enforced before actuate [40].",
        ),
        click.option(
            "--max-velocity-m-per-s",
            type=float,
            default=None,
            help="A measured device's velocity limit, enforced before actuate [2].",
        ),
        click.option(
            "--wave-filter-hz",
            type=float,
            default=None,
            metavar="HZ",
            help="Low-pass the received wave (a passive first-order filter) at HZ; 0: none "
            "(docs/findings.md) [100].",
        ),
        click.option(
            "--foxglove",
            default=None,
            metavar="HOST:PORT",
            help="Serve the log's channels live over Foxglove's WebSocket protocol (open "
            "ws://HOST:PORT in Foxglove; docs/foxglove.md); a loopback address unless "
            "--foxglove-public. loopback serves the teleoperator on PORT+1. Needs pip install "
            "'hapnet[live]'.",
        ),
        click.option(
            "--foxglove-public",
            "foxglove_public",
            is_flag=True,
            default=None,
            help="Let --foxglove bind an address other hosts reach. The live view has no "
            "authentication: anyone who connects sees the hand's position and force.",
        ),
        click.option(
            "--accept-resent",
            "accept_resent",
            is_flag=True,
            default=None,
            help="Let 'hapnet replay --send' open a session with this daemon. It replaces the "
            "live session, and the device plays the logged motion; refused by name otherwise.",
        ),
        click.option(
            "--exit-on-dead-link",
            "exit_on_dead_link_s",
            type=float,
            default=None,
            metavar="SECONDS",
            help="Exit 1 once the link has been down or one-way for SECONDS (from the start "
            "too), so a supervisor (systemd's Restart=on-failure) restarts the daemon [never].",
        ),
        click.option(
            "--fail-on-late",
            type=click.IntRange(min=0),
            default=None,
            metavar="N",
            help="Exit 1 if more than N frames arrived late (after their playout tick) on a side.",
        ),
        click.option(
            "--fail-on-fault",
            type=click.IntRange(min=0),
            default=None,
            metavar="N",
            help="Exit 1 if a measured device faulted more than N times on a side (every "
            "faulted tick counts; docs/devices.md §Safety). A reversed sign of force always "
            "fails the run.",
        ),
    ]
    for option in reversed(options):
        command = option(command)
    return command


SIMULATED = ("sim", "sim-measured", "sim-impedance")
"""The built-in devices: the simulated plants (``sim`` as wave ports; the others measured)."""


def _device(config: DaemonConfig) -> WavePort:
    """The side's device: the simulated plant, or a measured device behind its side's port
    (:mod:`hapnet.devices.sides`, chosen by what the codec's paths carry; on an mm path ``sim``
    and ``sim-measured`` are the same, DESIGN.md §10)."""
    env = environment(config.env)
    ts = 1.0 / config.fs_hz
    operator = config.role == "operator"
    intent = make_intent(config.scenario, env.wall_m, config.dof, config.seed)
    path = get_codec(config.codec).path
    if config.device == "sim" and path in SIMULATED_AS_WAVE_PORT:
        if operator:
            return TickHsiArm(config.b, ts, intent)
        return TickTeleoperator(config.b, ts, env, (config.dof,))
    device: Any
    if config.device in SIMULATED:
        robot = SimulatedImpedanceRobot if config.device == "sim-impedance" else SimulatedRobot
        device = (
            SimulatedHand(config.b, ts, intent)
            if operator
            else robot(config.b, ts, env, config.dof)
        )
    else:
        device = open_device(config.device, config.dof, ts)
    return measured_side(
        device,
        role=config.role,
        path=path,
        b_n_s_per_m=config.b,
        dof=config.dof,
        limits=config.port_limits(),
        clock_ns=time.monotonic_ns,
        ts_s=ts,
    )


Addresses = tuple[tuple[str, int], tuple[str, int] | None]


@dataclasses.dataclass(frozen=True, slots=True)
class PeerName:
    """A ``--peer`` given as a host name: resolved on the resolver's thread, again over time."""

    host: str
    port: int
    family: int


def _addresses(config: DaemonConfig) -> tuple[Addresses, PeerName | None]:
    """``--listen`` resolved once (a name that does not resolve exits 2); ``--peer`` as a literal
    address (a malformed one exits 2), or as a name for :class:`PeerResolver`, which retries a
    name that does not resolve yet instead of failing for good."""
    family, listen = resolve("--listen", *parse_address("listen", config.listen))
    if config.peer is None:
        if config.role == "operator":
            raise click.UsageError(
                "the operator needs --peer HOST:PORT (the teleoperator's address): the operator "
                "starts the handshake"
            )
        return (listen, None), None
    host, port = parse_address("peer", config.peer)
    if not literal_address(host):
        return (listen, None), PeerName(host, port, family)
    _, peer = resolve("--peer", host, port, family=family)
    if family == socket.AF_INET6 and "." in peer[0] and ":" not in peer[0]:
        peer = (f"::ffff:{peer[0]}", peer[1])
    return (listen, peer), None


def _service(
    config: DaemonConfig,
    key: bytes,
    addresses: Addresses | None = None,
) -> Service:
    listen, peer = addresses if addresses is not None else _addresses(config)[0]
    endpoint = Endpoint(
        config.endpoint(), key, os.urandom, peer=peer, wall_offset_ns=CLOCK_OFFSET_NS
    )
    if peer is None and config.peer is not None and config.role == "teleoperator":
        endpoint.set_allowed_hosts(frozenset())  # a --peer name not resolved yet: none so far
    ticks = None if config.seconds is None else round(config.seconds * config.fs_hz)
    dead_ns = (
        None if config.exit_on_dead_link_s is None else round(config.exit_on_dead_link_s * 1e9)
    )
    return Service(endpoint, _device(config), listen, ticks, dead_link_ns=dead_ns, say_link=True)


def _start_ticks(config: DaemonConfig, phase_ns: int = 0) -> TickLoop:
    """The tick thread, started and made real-time (before any log opens: the log's config says
    what it got). ``--realtime on`` refused exits here with status 1 and the reason."""
    ticks = TickLoop(config.realtime_request(), config.spin_us, phase_ns)
    try:
        state = ticks.start()
    except RealtimeRefusedError as exc:
        raise click.ClickException(str(exc)) from exc
    if state.refused:
        click.echo(f"{config.role}: real time not granted: {'; '.join(state.refused)}", err=True)
    return ticks


def _open_log(
    service: Service, config: DaemonConfig, path: Path | None, state: RealtimeState | None
) -> None:
    """The MCAP log at ``path`` and/or the live view (``--foxglove``): one writer process."""
    values = config.log_values(path or "")
    got = state.as_dict() if state is not None else {}
    values.update({f"realtime_{name}": value for name, value in got.items()})
    try:
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
        attach_log(service, path, values, config.foxglove)
    except OSError as exc:
        what = f"the log {path}" if path is not None else f"--foxglove {config.foxglove}"
        raise click.ClickException(f"cannot open {what}: {exc.strerror or exc}") from exc
    if path is not None:
        click.echo(f"{config.role} logging to {path}", err=True)
    if config.foxglove is not None:
        click.echo(f"{config.role} serving live on ws://{config.foxglove}", err=True)


def _daemon(
    role: str,
    config_file: Path | None,
    key_file: str | None,
    as_json: bool,
    overrides: dict[str, Any],
) -> None:
    fail_on_late = overrides.pop("fail_on_late", None)
    fail_on_fault = overrides.pop("fail_on_fault", None)
    try:
        config = load_config(config_file, role, {**overrides, "key_file": key_file})
        if config.key_file is None:
            raise click.UsageError("--key-file is required (create one with hapnet keygen)")
        key = load_key_file(config.key_file)
    except HapnetError as exc:
        raise command_error(exc, {**overrides, "key_file": key_file}, config_file) from exc
    try:
        addresses, peer_name = _addresses(config)
    except ResolveError as exc:
        raise click.UsageError(str(exc)) from exc
    except HapnetError as exc:  # a --peer that looks like an address and is none
        raise command_error(exc, overrides, config_file) from exc
    if config.log is not None and Path(config.log).is_dir():
        raise click.UsageError(
            f"--log {config.log} is a directory; give a file name (e.g. "
            f"{Path(config.log) / (role + '.mcap')})"
        )
    log = None if config.log is None else unique_paths([Path(config.log)])[0]
    try:
        service = _service(config, key, addresses)
    except HapnetError as exc:  # a device that does not load or open
        raise command_error(exc, overrides, config_file) from exc
    try:
        bound = service.open()
    except OSError as exc:
        detail = describe_os_error(exc)
        raise click.ClickException(f"cannot bind {config.listen}: {detail}") from exc
    # From here a SIGTERM stops the run cleanly, whenever it comes (the try below puts the
    # handlers back): before the socket was bound there was nothing to stop cleanly.
    hold_stop_signals()
    ticks: TickLoop | None = None
    resolver = None
    try:
        if peer_name is not None:
            resolver = PeerResolver(
                service.endpoint, "--peer", peer_name.host, peer_name.port, peer_name.family
            )
            resolver.resolve_once()  # at once, here: a name that resolves is there for tick 0
        ticks = _start_ticks(config)
        if log is not None or config.foxglove is not None:
            _open_log(service, config, log, ticks.state)
        click.echo(f"{role} listening on {bound[0]}:{bound[1]}", err=True)
        if resolver is not None:
            resolver.start()
        notifier = Notifier()
        ticks.notifier = notifier
        notifier.send(f"READY=1\nSTATUS={role} listening on {bound[0]}:{bound[1]}")

        async def main() -> tuple[DaemonSummary, int]:
            assert ticks is not None
            errors = await serve([(ticks, [service])])
            return service.summary(), errors

        summary, errors = run(main)
        notifier.send("STOPPING=1")
    finally:
        release_stop_signals()
        if resolver is not None:
            resolver.stop()
        if ticks is not None:
            ticks.close()  # the tick thread has ended: nothing pings any more
            if ticks.notifier is not None:
                ticks.notifier.close()
        service.close()  # after an error at start (after a run it was closed already)
    click.echo(json.dumps(to_json(summary)) if as_json else format_summaries({role: summary}))
    bounded = config.seconds is not None
    _exit_verdict({role: (service, summary)}, errors, fail_on_late, bounded, fail_on_fault)


def _exit_verdict(
    sides: dict[str, tuple[Service, DaemonSummary]],
    internal_errors: int,
    fail_on_late: int | None = None,
    bounded: bool = False,
    fail_on_fault: int | None = None,
) -> None:
    """Headlines on stderr for what the user must know, and exit 1 if the run failed: a refused
    handshake, a dead link under --exit-on-dead-link, late frames beyond --fail-on-late, device
    faults beyond --fail-on-fault, a device with the other sign of force, and (a run of
    --seconds) a link that never carried data both ways."""
    failed = internal_errors > 0
    if internal_errors:
        click.echo(f"hapnet: {internal_errors} internal error(s); see above", err=True)
    for role, (service, summary) in sides.items():
        verdict = health(to_json(summary))
        for line in verdict.headlines(role):
            click.echo(line, err=True)
        if fail_on_late is not None and verdict.late_frames > fail_on_late:
            click.echo(f"{role}: {verdict.late_frames} late frames > --fail-on-late {fail_on_late}",
                       err=True)  # fmt: skip
            failed = True
        if fail_on_fault is not None and verdict.device_faults > fail_on_fault:
            click.echo(
                f"{role}: {verdict.device_faults} device faults > --fail-on-fault {fail_on_fault}",
                err=True,
            )
            failed = True
        statuses = summary.rx.statuses
        if service.failure:
            click.echo(f"{role}: {service.failure}", err=True)
            failed = True
        elif service.endpoint.refusal:
            fails = service.endpoint.refusal_fails_run
            after = "" if fails else " (a matching peer was served after it)"
            click.echo(f"{role}: refused a handshake: {service.endpoint.refusal}{after}", err=True)
            failed = failed or fails
        if statuses.get("bad_version"):
            click.echo(
                f"{role}: {statuses['bad_version']} datagram(s) of another wire version refused "
                "(is the peer an older hapnet?)",
                err=True,
            )
        if not summary.session.sessions and not service.failure:
            click.echo(f"{role}: no session was established with the peer", err=True)
        link = summary.link
        if bounded and link is not None and not link.both_ways_seen and not service.failure:
            failed = True  # (the headline above said why)
    if failed:
        sys.exit(1)


def _daemon_command(role: str, extra: list[Callable[[F], F]]) -> click.Command:
    def run_daemon(
        config: Path | None, key_file: str | None, as_json: bool, **overrides: Any
    ) -> None:
        _daemon(role, config, key_file, as_json, overrides)

    command: F = run_daemon

    command.__doc__ = (
        f"Run the {role} daemon: a simulated "
        + ("hand on the haptic interface" if role == "operator" else "robot and environment")
        + """.

    Exchanges compressed waves with its peer over UDP at one datagram per k ticks per path,
    and prints a summary at exit. Options override the --config file. The operator starts an
    authenticated handshake (Noise NNpsk0 with the key file) to --peer; the teleoperator answers
    it and learns the operator's address from it (with --peer, only that host may). Both sides
    follow the peer's newest authentic datagram to a new address, say in every datagram whether
    they hear the other, and hold their device safe when the link is not both ways; a line on
    stderr reports each change of the link.

    Both sides must agree on --codec, --k, --dof, --b and the rate: a peer that differs is refused
    by name ("peer has k = 20; this side k = 10"). Exit status: 0 ok; 1 a runtime failure (a
    refused handshake: the operator exits at once, the teleoperator at the end of its run; with
    --seconds, a link that never carried data both ways; --exit-on-dead-link; --fail-on-late
    or --fail-on-fault exceeded; a device with the other sign of force, at once; an internal
    error); 2 a usage error (a bad flag, a --peer written as an address that is none).
    """
    )
    decorators: list[Callable[[F], F]] = [
        click.option(
            "--config",
            type=click.Path(exists=True, dir_okay=False, path_type=Path),
            default=None,
            help="TOML config file (see deploy/).",
        ),
        click.option("--listen", default=None, help="HOST:PORT to bind [127.0.0.1:0]."),
        click.option(
            "--peer",
            default=None,
            help="HOST:PORT of the other side: an IPv4/IPv6 address, or a host name resolved "
            "again over time (retried until it resolves, a line per attempt). Required for the "
            "operator (HELLOs go there and to where the peer was last heard). On the "
            "teleoperator it names the host(s) that may open a session, any port (a NAT may "
            "rebind it); without it any holder of the key may. Both sides follow the peer's "
            "newest authentic datagram to a new address (PROTOCOL.md).",
        ),
        click.option("--key-file", default=None, help="Pre-shared key (mode 600)."),
        click.option(
            "--log",
            type=str,
            default=None,
            help="Write an MCAP log (Foxglove, hapnet replay) here; an existing file is never "
            "overwritten: -1, -2... is added to the name.",
        ),
        *extra,
    ]
    for option in reversed(decorators):
        command = option(command)
    return click.command(name=role)(_common(command))


operator = _daemon_command(
    "operator",
    [
        click.option(
            "--scenario",
            type=click.Choice(list(SCENARIOS)),
            default=None,
            help="What the simulated hand does [probe].",
        ),
    ],
)
teleoperator = _daemon_command(
    "teleoperator",
    [
        click.option(
            "--env",
            type=click.Choice(list(ENVIRONMENTS)),
            default=None,
            help="Simulated environment [medium].",
        ),
    ],
)


@click.command()
@click.option("--env", type=click.Choice(list(ENVIRONMENTS)), default=None)
@click.option("--scenario", type=click.Choice(list(SCENARIOS)), default=None)
@click.option(
    "--log-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write operator.mcap and teleoperator.mcap here (created if missing; existing files "
    "are kept and the new pair gets -1, -2... in its names).",
)
@_common
def loopback(
    as_json: bool, env: str | None, scenario: str | None, log_dir: Path | None, **overrides: Any
) -> None:
    """Run both daemons on 127.0.0.1 in one process, with the embedded (public) demo key.

    No configuration needed. Prints both exit summaries side by side (--json: one object with
    "operator" and "teleoperator").
    """
    fail_on_late = overrides.pop("fail_on_late", None)
    fail_on_fault = overrides.pop("fail_on_fault", None)
    if overrides.get("seconds") is None:
        overrides["seconds"] = 10.0
    try:
        configs = [
            load_config(None, role, {**overrides, "env": env, "scenario": scenario})
            for role in ("operator", "teleoperator")
        ]
        if configs[1].foxglove is not None:  # two writer processes: the next port for the second
            host, port = parse_address("foxglove", configs[1].foxglove)
            configs[1] = dataclasses.replace(configs[1], foxglove=f"{host}:{port + 1}")
    except HapnetError as exc:
        raise command_error(exc, overrides) from exc
    logs: list[Path | None] = [None, None]
    if log_dir is not None:
        logs = list(unique_paths([log_dir / f"{c.role}.mcap" for c in configs]))
    services: list[Service] = []
    ticks: list[TickLoop] = []
    try:
        for config in configs:
            listen = parse_address("listen", config.listen)
            try:
                services.append(_service(config, LOOPBACK_KEY, (listen, None)))
            except HapnetError as exc:
                raise command_error(exc, overrides) from exc
        op, to = services
        hold_stop_signals()
        try:
            op.endpoint.set_peer(to.open())
            to.endpoint.set_peer(op.open())
        except OSError as exc:
            raise click.ClickException(f"cannot bind: {describe_os_error(exc)}") from exc
        # One tick thread per side, as on two hosts: neither side's tick waits for the other's.
        # Half a period apart, so the two do not wake into one GIL at once.
        for config in configs:
            period_ns = round(1e9 / config.fs_hz)
            ticks.append(_start_ticks(config, phase_ns=len(ticks) * period_ns // 2))
        for service, config, log, ticker in zip(services, configs, logs, ticks, strict=True):
            if log is not None or config.foxglove is not None:
                _open_log(service, config, log, ticker.state)

        async def main() -> tuple[LoopbackSummary, int]:
            errors = await serve([(t, [s]) for t, s in zip(ticks, services, strict=True)])
            return LoopbackSummary(op.summary(), to.summary()), errors

        summaries, errors = run(main)
    finally:
        release_stop_signals()
        for ticker in ticks:
            ticker.close()
        for service in services:
            service.close()
    both = {"operator": summaries.operator, "teleoperator": summaries.teleoperator}
    click.echo(json.dumps(to_json(summaries)) if as_json else format_summaries(both))
    sides = {s.endpoint.config.role: (s, both[s.endpoint.config.role]) for s in services}
    _exit_verdict(sides, errors, fail_on_late, bounded=True, fail_on_fault=fail_on_fault)


@click.command()
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
def keygen(path: Path) -> None:
    """Write a new random pre-shared key to PATH (mode 600; never overwrites)."""
    try:
        generate_key_file(path)
    except FileExistsError as exc:
        raise click.ClickException(f"{path} exists; refusing to overwrite a key") from exc
    click.echo(f"wrote {path}: copy it to the other host over a secure channel (scp), mode 600")
