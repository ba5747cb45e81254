"""Every codec judged against the true environment (prints numbers; not a test).

For raw, iDS, eDS, edsev, db, dbp and mm in rigid, medium and soft, at levels 1, 4, 10, 18 and 40
(k for the budgeted codecs and mm, the deadband in % for db and dbp, a label for raw), judged by the
model observer of docs/perceive.md against ``--standard direct`` (the same hand, arm and handle
touching the environment with no link, :class:`hapnet.plant.direct.DirectTouch`):

* the compliance the stiffness cue reads in the comparison, against what it reads in the true
  environment (the cohort's mean loading-phase compliance, mm/N; the ratio in %);
* the cohort's pooled two-sided P(correct) ("which one is different"; 0.5: indistinguishable,
  the binomial standard error at 12 × 30 trials is 0.026).

    python bench/bench_truth.py [--participants 12] [--trials 30] [--seed 0] [--jobs 2]
        [--codecs raw,ids,eds,edsev,db,dbp,mm]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

from hapnet.perceive.experiment import ExperimentConfig, collect_all, judge
from hapnet.perceive.stimuli import Cues

CODECS = ("raw", "ids", "eds", "edsev", "db", "dbp", "mm")
ENVIRONMENTS = ("rigid", "medium", "soft")
LEVELS = (1, 4, 10, 18, 40)


def _mean_compliance(cues: Cues) -> float:
    values = cues.compliance_mm_per_n[np.isfinite(cues.compliance_mm_per_n)]
    return float(values.mean()) if values.size else math.nan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=12)
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--codecs", default=",".join(CODECS), help="comma-separated subset of " + ",".join(CODECS)
    )
    args = parser.parse_args()
    codecs = tuple(c for c in args.codecs.split(",") if c)
    unknown = set(codecs) - set(CODECS)
    if unknown or not codecs:
        parser.error(f"--codecs {args.codecs}: choose from {','.join(CODECS)}")
    config = ExperimentConfig(
        participants=args.participants,
        trials=args.trials,
        seed=args.seed,
        levels_cr=LEVELS,
        standard="direct",
    )
    started = time.perf_counter()
    conditions = [(codec, env) for env in ENVIRONMENTS for codec in codecs]
    sets = collect_all(conditions, config, workers=args.jobs)
    print(
        f"# {platform.machine()}, Python {platform.python_version()}, seed {args.seed}, "
        f"{args.participants} participants × {args.trials} trials per level, standard direct"
    )
    print("# per level: compliance read / the truth's (%), then two-sided P(correct)")
    header = "  ".join(f"{k:>13}" for k in LEVELS)
    for env in ENVIRONMENTS:
        truth = _mean_compliance(
            Cues.join(list(sets[conditions.index((codecs[0], env))].standards))
        )
        print(f"\n{env}: the true environment reads {truth:.3f} mm/N")
        print(f"{'codec':<6}  {header}")
        for codec in codecs:
            stimuli = sets[conditions.index((codec, env))]
            result = judge(stimuli)
            cells = []
            for comparison, p in zip(
                stimuli.comparisons, result.pooled(two_sided=True), strict=True
            ):
                ratio = _mean_compliance(comparison) / truth - 1.0
                cells.append(f"{ratio:+6.0%} {p:.2f}".rjust(13))
            flags = "" if stimuli.stable and stimuli.passive else "  (NOT stable/passive)"
            print(f"{codec:<6}  " + "  ".join(cells) + flags)
    load = os.getloadavg()[0]
    print(f"\n# {time.perf_counter() - started:.0f} s wall, load average {load:.2f}")


if __name__ == "__main__":
    main()
