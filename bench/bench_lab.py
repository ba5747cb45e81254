"""Codec × link cap in the namespace lab (needs root): loss, delay, bit rate, margins.

python bench/bench_lab.py [--seconds 5] [--profiles clean,cap1m,cap200k,cap100k,wan20]

Each run is ``hapnet lab`` (two namespaces, veth, tbf caps, netem or hapnet impair) with both
sides logged; the numbers come from the daemons' summaries and the two-log replay report.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
from pathlib import Path
from typing import Any

from hapnet.keys import generate_key_file
from hapnet.netlab import Lab, PairRun, can_make_namespaces, get_profile, run_pair
from hapnet.record.reader import read_log
from hapnet.record.report import run_report
from hapnet.results import to_json

CODECS = (("raw", 1), ("ids", 10), ("eds", 10))


def _rx(summary: dict[str, Any]) -> dict[str, Any]:
    for name in ("command", "reflection"):
        path: dict[str, Any] = summary[name]
        if path["direction"] == "rx":
            return path
    raise ValueError("no such path")


def one(profile: str, codec: str, k: int, seconds: float, margin_ms: float) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        key = Path(tmp) / "k.key"
        generate_key_file(key)
        with Lab(get_profile(profile)) as lab:
            result: dict[str, Any] = run_pair(
                lab, str(key), PairRun(codec, k, seconds, margin_ms, log_dir=tmp)
            )
        logs = [read_log(Path(tmp) / f"{r}.mcap") for r in ("operator", "teleoperator")]
    report = to_json(run_report(logs))
    rows = []
    for name, path in report["paths"].items():
        receiver = result["teleoperator" if name == "command" else "operator"]
        rx = _rx(receiver)
        sent = path["sent"] - path["sent_before_receiver_started"]
        rows.append(
            f"| {profile} | {codec} {k} | {name} | {100 * path['lost'] / sent:.1f} | "
            f"{rx['late']} | {path['transit_ms']['p50']:.2f} / {path['transit_ms']['p99']:.2f} | "
            f"{rx['bitrate_bps'] / 1e3:.1f} | {min(path['min_margin_j']):.2g} | "
            f"{min(path['final_margin_j']):.3g} | {path['passive']} |"
        )
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--profiles", default="clean,cap1m,cap200k,cap100k,wan20")
    parser.add_argument("--margin-ms", type=float, default=12.0, help="the daemons' margin")
    args = parser.parse_args()
    reason = can_make_namespaces()
    if reason:
        raise SystemExit(f"needs network namespaces (root): {reason}")
    print(
        f"# {platform.machine()}, Python {platform.python_version()}, {args.seconds:g} s per run, "
        f"playout margin {args.margin_ms:g} ms, medium environment, probe scenario"
    )
    print(
        "| profile | codec k | path | lost % | late | transit ms p50 / p99 | rx kbit/s | "
        "min margin J | final margin J | passive |"
    )
    print("|---|---|---|---:|---:|---|---:|---:|---:|---|")
    for profile in args.profiles.split(","):
        for codec, k in CODECS:
            print(one(profile, codec, k, args.seconds, args.margin_ms), flush=True)


if __name__ == "__main__":
    main()
