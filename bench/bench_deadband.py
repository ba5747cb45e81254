"""The two deadbands in the closed loop: ``db`` (the exact hold, which the ledger cuts) against
``dbp`` (the band's inner edge held, a frame when the ledger could not pay), beside raw. Prints
numbers; not a test.

Per environment and threshold: frames on each path, held samples the decoders' ledgers cut
(enforced), the displayed force's error against raw's run (RMS), its ripple (the force
band-passed to 30-300 Hz, perceive's ripple band, RMS after the first 0.5 s), and the frequency
of the ripple's largest spectral peak. Also the thread CPU of the runs and the load average.

python bench/bench_deadband.py [--seconds 4] [--levels 5 10 20]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from hapnet.perceive.cues import RIPPLE_BAND_HZ, band_pass
from hapnet.sim.loop import SimConfig, SimRun, simulate

SETTLE_S = 0.5
"""The first half second is left out of the ripple: the start's transient, not a limit cycle."""


def ripple(run: SimRun) -> tuple[float, float]:
    """The ripple's RMS in N and its largest spectral peak in Hz (the displayed force, in
    perceive's ripple band)."""
    ts = run.config.ts_s
    band = band_pass(run.traces.hsi_force_n, ts, RIPPLE_BAND_HZ)[round(SETTLE_S / ts) :, 0]
    spectrum = np.abs(np.fft.rfft(band))
    freqs = np.fft.rfftfreq(band.size, ts)
    return float(np.sqrt(np.mean(band**2))), float(freqs[int(np.argmax(spectrum))])


def row(name: str, run: SimRun, raw: SimRun) -> str:
    error = run.traces.hsi_force_n[:, 0] - raw.traces.hsi_force_n[:, 0]
    rms, peak = ripple(run)
    return (
        f"| {run.config.env} | {name} | {run.command.frames} / {run.reflection.frames} | "
        f"{run.command.enforced_samples} / {run.reflection.enforced_samples} | "
        f"{np.sqrt(np.mean(error**2)):.3f} | {rms:.4f} | {peak:.0f} | {run.passive} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--levels", type=int, nargs="+", default=[5, 10, 20])
    args = parser.parse_args()
    start = time.thread_time()
    print(f"# {args.seconds:g} s per run, 1 DoF, seed 0; load average {os.getloadavg()[0]:.2f}")
    print(
        "| env | codec | frames command / reflection | enforced samples | force error vs raw "
        "N RMS | ripple N RMS | ripple peak Hz | passive |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for env in ("rigid", "medium", "soft"):
        base = SimConfig(codec="raw", k=1, env=env, seconds=args.seconds)
        raw = simulate(base)
        print(row("raw", raw, raw))
        for level in args.levels:
            for codec in ("db", "dbp"):
                run = simulate(dataclasses.replace(base, codec=codec, k=level))
                print(row(f"{codec} {level} %", run, raw))
    print(f"# thread CPU {time.thread_time() - start:.1f} s; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
