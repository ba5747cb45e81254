"""What measuring a device costs the loop: the simulated plants as wave ports (the HSI solved
implicitly with the wave, DESIGN.md §5 trap 1) against the same plants behind the device protocol
(measured, then actuated: the explicit scattering of hapnet.devices.port), and behind the
impedance port (the robot commanded by a position set-point its servo holds). Prints a table;
not a test.

python bench/bench_devices.py [--seconds 10]
python bench/bench_devices.py --signs [--seconds 4]  # docs/devices.md §Convention

``--signs`` runs the same measured plants with the right signs and with one side's device
module written the other way round (its force negated), and prints, per run, the tick of the
first contact and of the sign check's trip (hapnet.devices.sign).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
from typing import Any

import numpy as np

import hapnet.sim.loop as loop
from hapnet.devices.mm import MmOperatorPort, MmTeleoperatorPort
from hapnet.devices.port import ImpedancePort, OperatorPort, TeleoperatorPort
from hapnet.devices.sign import CONTACT_FLOOR_N
from hapnet.devices.sim import SimulatedHand, SimulatedRobot
from hapnet.sim.loop import SimConfig, simulate
from hapnet.sim.report import report

CASES = [("raw", 1), ("eds", 10)]
DELAYS_MS = (0.0, 5.0, 20.0)
ENVIRONMENTS = ("free", "rigid", "medium", "soft")


PORTS: list[object] = []


def _spy(cls: Any) -> Any:
    """The port class, recording each instance (for its clip and fault counters)."""

    class Spied(cls):  # type: ignore[misc]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            PORTS.append(self)

    return Spied


setattr(loop, "OperatorPort", _spy(OperatorPort))  # noqa: B010 (the simulator builds these)
setattr(loop, "TeleoperatorPort", _spy(TeleoperatorPort))  # noqa: B010
setattr(loop, "ImpedancePort", _spy(ImpedancePort))  # noqa: B010
setattr(loop, "MmOperatorPort", _spy(MmOperatorPort))  # noqa: B010
setattr(loop, "MmTeleoperatorPort", _spy(MmTeleoperatorPort))  # noqa: B010


def _counts() -> str:
    """Clipped ticks and faults of the run's two ports (operator, teleoperator)."""
    if not PORTS:
        return "- | -"
    op, to = PORTS[0], PORTS[1]
    clipped = f"{op.clipped_ticks} / {to.clipped_ticks}"  # type: ignore[attr-defined]
    faults = sum(op.faults.values()) + sum(to.faults.values())  # type: ignore[attr-defined]
    return f"{clipped} | {faults}"


def row(config: SimConfig) -> str:
    """One run and its raw reference with the same device model."""
    PORTS.clear()
    run = simulate(config)
    counts = _counts()
    raw = simulate(dataclasses.replace(config, codec="raw", k=1))
    t = report(run, raw).transparency
    peak = float(np.abs(run.traces.hsi_force_n).max())
    stiffness = (
        "-" if np.isnan(t.displayed_stiffness_n_per_m) else f"{t.displayed_stiffness_n_per_m:.1f}"
    )
    return (
        f"| {config.env} | {config.codec} {config.k} | {config.delay_ms:g} | {config.device} | "
        f"{peak:.1f} | {t.force_rms_error_n:.3f} | {t.position_rms_error_m * 1e3:.2f} | "
        f"{stiffness} | {counts} | {'yes' if run.stable else 'NO'} | "
        f"{'yes' if run.passive else 'NO'} |"
    )


def _reversed(side: str) -> Any:
    """Undo-able patches of the simulated device adapters that negate one side's force."""
    if side == "operator":
        actuate = SimulatedHand.actuate

        def reversed_actuate(self: SimulatedHand, force_n: Any) -> None:
            actuate(self, -np.asarray(force_n))

        setattr(SimulatedHand, "actuate", reversed_actuate)  # noqa: B010
        return lambda: setattr(SimulatedHand, "actuate", actuate)
    if side == "teleoperator":
        measure = SimulatedRobot.measure

        def reversed_measure(self: SimulatedRobot) -> Any:
            x, f = measure(self)
            return x, -f

        setattr(SimulatedRobot, "measure", reversed_measure)  # noqa: B010
        return lambda: setattr(SimulatedRobot, "measure", measure)
    return lambda: None


def sign_row(config: SimConfig, side: str) -> str:
    """One run with ``side``'s sign reversed (or none): first contact and the trip, in ticks."""
    PORTS.clear()
    undo = _reversed(side)
    try:
        run = simulate(config)
    finally:
        undo()
    touched = np.abs(run.traces.to_force_n[:, 0]) >= CONTACT_FLOOR_N  # what the check sees
    contact = int(np.argmax(touched)) if touched.any() else None
    trips = []
    for port, name in zip(PORTS, ("operator", "teleoperator"), strict=True):
        if port.sign_fault is not None:  # type: ignore[attr-defined]
            held = run.traces.hsi_force_n if name == "operator" else run.traces.to_command_m_per_s
            zero_from = len(held) - int(np.argmax(held[::-1, 0] != 0.0))
            after = "" if contact is None else f" ({zero_from - contact:+d} ms from contact)"
            trips.append(f"{name} at {zero_from} ms{after}")
    return (
        f"| {side} | {config.env} | {config.codec} {config.k} | {config.delay_ms:g} | "
        f"{'-' if contact is None else contact} | {'; '.join(trips) or '-'} |"
    )


def signs(seconds: float) -> None:
    """The sign checks against the right and the reversed signs."""
    print("| reversed | env | codec k | delay ms | first contact ms | sign trips |")
    print("|---|---|---|---:|---:|---|")
    for side in ("none", "operator", "teleoperator"):
        for env in ENVIRONMENTS:
            for codec, k in [*CASES, ("mm", 18), ("mm", 40)] if side == "none" else CASES:
                for delay in DELAYS_MS:
                    config = SimConfig(
                        codec=codec, k=k, env=env, seconds=seconds, delay_ms=delay,
                        device="sim-measured",
                    )  # fmt: skip
                    print(sign_row(config, side), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=None)
    parser.add_argument("--signs", action="store_true", help="the sign checks (see above)")
    args = parser.parse_args()
    if args.signs:
        signs(args.seconds or 4.0)
        return
    args.seconds = args.seconds or 10.0
    print(
        f"# {platform.machine()}, Python {platform.python_version()}; {args.seconds:g} s, probe "
        "scenario, seed 0, b = 40 N·s/m; force limit 312 N (the rig's peak) on the measured ports"
    )
    print("| env | codec k | delay ms | device | peak HSI force N | F err N | x err mm | "
          "K displayed N/m | clipped ticks op / to | faults | stable | passive |")  # fmt: skip
    print("|---|---|---:|---|---:|---:|---:|---:|---|---:|---|---|")
    for env in ENVIRONMENTS:
        for codec, k in CASES:
            for delay in DELAYS_MS:
                for device in ("sim", "sim-measured", "sim-impedance"):
                    config = SimConfig(
                        codec=codec, k=k, env=env, seconds=args.seconds, delay_ms=delay,
                        device=device,
                    )  # fmt: skip
                    print(row(config), flush=True)


if __name__ == "__main__":
    main()
