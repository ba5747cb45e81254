"""``hapnet perceive``: the paper's psychophysical experiment with a model observer."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import click

from hapnet.core.codecs import codec_names, get_codec
from hapnet.core.paths import path_kind
from hapnet.errors import ConfigError, HapnetError
from hapnet.perceive.cohort import RATE_HZ
from hapnet.perceive.experiment import (
    CALIBRATION_ANCHOR,
    LEVELS_CR,
    PAPER_SIGMA,
    PAPER_THRESHOLD,
    ConditionResult,
    ExperimentConfig,
    calibrate,
    collect,
    paper_checks,
    run_conditions,
)
from hapnet.perceive.fit import require_psignifit
from hapnet.perceive.observer import CUES, ObserverParams
from hapnet.perceive.results import Anchor, CalibrationResult, outcome, perceive_result
from hapnet.perceive.stimuli import DIRECT, STANDARDS
from hapnet.plant.environment import BILATERAL, ENVIRONMENTS
from hapnet.results import to_json

from .errors import command_error
from .options import impedance_option, mm_added_compliance_option, wave_filter_option
from .plotting import save_plot
from .progress import Progress

# Free space has no surface to judge the compliance of.
PERCEIVE_ENVIRONMENTS = [name for name in (*ENVIRONMENTS, *BILATERAL) if name != "free"]
PAPER_ENVIRONMENTS = ("rigid", "medium", "soft")
PAPER_CODECS = ("ids", "eds")


def _paper(codec: str, env: str, standard: str) -> str:
    relation, value = PAPER_THRESHOLD.get((codec, env), ("", math.nan))
    if not relation or standard != "raw":  # the paper's values are against its raw standard
        return "-"
    return f"{value:.2f}" if relation == "=" else f"≥{value:.2f}"


def format_table(results: list[ConditionResult], params: ObserverParams) -> str:
    """The conditions beside the paper's values, and the paper's findings checked."""
    config = results[0].config
    lines = [
        f"hapnet perceive: {config.participants} participants × {len(config.levels_cr)} CR levels "
        f"× {config.trials} trials, delay {config.delay_ms:g} ms, seed {config.seed}, "
        f"noise scale s = {params.noise_scale:g}",
        f"rig: b {config.b_n_s_per_m:g} N·s/m, wave filter "
        f"{f'{config.wave_filter_hz:g} Hz' if config.wave_filter_hz else 'off'}, press rate "
        f"{config.press_rate_hz[0]:g}-{config.press_rate_hz[1]:g} Hz, {config.phases} frame "
        f"phase(s); vibration felt above {params.felt_vibration_um:.3g} µm "
        f"({params.vibration_threshold_um:g} µm + {params.vibration_margin_db:g} dB)",
        f"standard: {_standard_text(config.standard)}",
        f"{'codec':<6} {'env':<7} {'CR_DT ± SE':>14} {'paper':>7} {'σ_DT ± SE':>14} {'paper':>6} "
        f"{'<grid':>5} {'>grid':>5} {'passive':>7} {'stable':>6}  by one cue: "
        f"{'stiff':>6} {'loss':>6} {'vib':>6}",
    ]
    for r in results:
        mean, se = r.threshold
        sigma, sigma_se = r.sigma
        paper_sigma = PAPER_SIGMA.get((r.codec, r.env)) if config.standard == "raw" else None
        paper = _paper(r.codec, r.env, config.standard)
        lines.append(
            f"{r.codec:<6} {r.env:<7} {f'{mean:.2f} ± {se:.2f}':>14} {paper:>7} "
            f"{f'{sigma:.2f} ± {sigma_se:.2f}':>14} "
            f"{'-' if paper_sigma is None else f'{paper_sigma:.1f}':>6} "
            f"{r.below_grid:>5} {r.beyond_grid:>5} {'yes' if r.passive else 'NO':>7} "
            f"{'yes' if r.stable else 'NO':>6}  {'':>12}"
            + " ".join(_by_cue(r, cue) for cue in CUES)
        )
    lines.append(
        "pooled P(correct) per CR level, one-sided (named more compliant) / two-sided (named "
        "different); 0.5 is chance:"
    )
    for r in results:
        two_mean, two_se = r.two_sided_threshold
        beyond = r.two_sided_beyond_grid
        lines.append(
            f"  {r.codec} {r.env}: "
            + "  ".join(
                f"{k}: {one:.2f}/{two:.2f}"
                for k, one, two in zip(
                    r.config.levels_cr, r.pooled(), r.pooled(two_sided=True), strict=True
                )
            )
            + f"   two-sided 75 %: {two_mean:.2f} ± {two_se:.2f}"
            + (f" ({beyond} > grid)" if beyond else "")
        )
        if r.by_cue:
            lines.append(
                "    two-sided by one cue: "
                + "; ".join(
                    f"{_SHORT[cue]} " + " ".join(f"{p:.2f}" for p in two_sided)
                    for cue, _, _, _, two_sided in r.by_cue
                )
            )
    for r in results:
        if r.below_chance:
            levels = ", ".join(str(k) for k in r.below_chance)
            lines.append(
                f"  {r.codec} {r.env}: below chance at CR {levels}: the comparison felt stiffer; "
                "the paper's question does not score that as a detection, so CR_DT is not one"
            )
    for codec in sorted({r.codec for r in results}):
        if not get_codec(codec).budgeted:
            lines.append(f"  {codec}: its levels and CR_DT are the deadband in %, not a rate")
    checks = paper_checks(results)
    if config.delay_ms != 0:
        lines.append("(the paper's values are without network delay: not checked at this delay)")
    if checks:
        lines.append("the paper's findings in this model:")
        for check in checks:
            mark = "holds" if check["holds"] else "NOT  "
            lines.append(f"  {mark}  {check['claim']}: {check['detail']}")
    lines.append(
        "(<grid / >grid: participants whose threshold lies below the smallest / beyond the largest"
        " CR tested, extrapolations; an unstable condition's thresholds mean little; by one cue:"
        " the threshold judged by stiffness, loss (hysteresis) or vibration alone, '>' when most"
        " participants never reach it on the grid)"
    )
    return "\n".join(lines)


_SHORT = {"compliance": "stiff", "hysteresis": "loss", "vibration": "vib"}


def _default_standard(codec: str | None) -> str:
    """raw for the paper's codecs (its table is against raw), the true environment for any
    other codec (a comparison a user of the codec cares about)."""
    return "raw" if codec is None or codec in PAPER_CODECS else DIRECT


def _standard_text(standard: str) -> str:
    if standard == DIRECT:
        return "direct (the true environment, no link); the paper's values are not checked"
    return "raw (the paper's: raw's rendering through the same link)"


def _by_cue(result: ConditionResult, cue: str) -> str:
    for name, mean, _, beyond, _ in result.by_cue:
        if name == cue:
            if 2 * beyond > len(result.participants):
                return f"{'>' + str(max(result.config.levels_cr)):>6}"
            return f"{mean:>6.2f}"
    return f"{'-':>6}"


def _conditions(codec: str | None, env: str | None) -> list[tuple[str, str]]:
    if codec is not None and path_kind(get_codec(codec)).walls_only and env in BILATERAL:
        # mm's robot publishes a unilateral wall (docs/mm.md): an attached spring, damper or
        # mass is not a model it has, so its "threshold" there would measure nothing.
        raise ConfigError("env", env, f"a wall (rigid, medium or soft) for {codec}")
    codecs = PAPER_CODECS if codec is None else (codec,)
    envs = PAPER_ENVIRONMENTS if env is None else (env,)
    return [(c, e) for c in codecs for e in envs]


MM_LEVELS_CR = (1, 4, 10, 18, 40, 70, 100)
"""mm's default levels: its byte budget goes well past the paper's 20 (the goals are 18 and
40), and a threshold beyond the grid is only an extrapolation."""


def _levels(text: str | None, codec: str | None) -> tuple[int, ...]:
    """``--levels`` as typed, or the default for ``codec``."""
    if text is None:
        return MM_LEVELS_CR if codec == "mm" else LEVELS_CR
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(
            "levels", text, "3 or more increasing integers from 1 to 1000, comma-separated"
        ) from None


@click.command()
@click.option(
    "--codec",
    type=click.Choice(codec_names()),
    default=None,
    help="Codec of the comparison stimulus (for db and dbp the levels are their deadband in %). "
    "Default: iDS and eDS, as in the paper.",
)
@click.option(
    "--env",
    type=click.Choice(PERCEIVE_ENVIRONMENTS),
    default=None,
    help="Remote environment: a wall (rigid 0, medium 4, soft 13 mm/N; default: all three) or "
    "attached to the handle (spring 4 mm/N, damper 20 N·s/m, inertia 1 kg with 20 N·s/m: the "
    "delay tests' environments, bench/bench_delay.py).",
)
@click.option(
    "--delay-ms",
    type=float,
    default=0.0,
    show_default=True,
    help="One-way network delay per path, for both stimuli.",
)
@click.option(
    "--participants",
    type=int,
    default=12,
    show_default=True,
    help="Simulated participants (12 in the paper).",
)
@click.option(
    "--trials", type=int, default=30, show_default=True, help="Trials per participant per CR."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds cohort and trials.")
@impedance_option("The rig's wave impedance b in N·s/m (the paper gives none; 40 is hapnet's).")
@wave_filter_option("The rig's passive low-pass on each received wave; 0: none.")
@click.option(
    "--press-rate-hz",
    type=(float, float),
    default=RATE_HZ,
    show_default=True,
    metavar="LOW HIGH",
    help="Range the participants' typical press rates are drawn from (the published range of "
    "touch frequencies in softness discrimination, docs/perceive.md).",
)
@click.option(
    "--phases",
    type=int,
    default=4,
    show_default=True,
    help="Frame phases between the two paths that each level's trials are spread over.",
)
@click.option(
    "--noise-scale",
    type=float,
    default=1.0,
    show_default=True,
    help="Scales the observer's internal noises (1: the literature's Weber fractions); never "
    "its vibration threshold.",
)
@click.option(
    "--vibration-margin-db",
    type=float,
    default=6.0,
    show_default=True,
    help="How far above the published detection threshold a vibration must be to be noticed "
    "in active touch.",
)
@click.option(
    "--loss-both-ways",
    is_flag=True,
    help="Sensitivity analysis: count a noticed drop in the contact's loss (hysteresis) as "
    "evidence too, not only an excess.",
)
@click.option(
    "--calibrate",
    "do_calibrate",
    is_flag=True,
    help="Sensitivity analysis: the s that would put eDS in the medium environment at the "
    "paper's 9.23 (nothing else uses it).",
)
@click.option(
    "--jobs",
    type=int,
    default=None,
    help="Processes to run stimuli in [the machine's CPUs]; results do not depend on it.",
)
@mm_added_compliance_option(" docs/mm.md measures both.")
@click.option(
    "--levels",
    "levels_text",
    default=None,
    metavar="K,K,...",
    help="The CR levels tested, 3 or more increasing integers from 1 to 1000 [1,2,4,7,10,15,20, "
    "the paper's; for mm 1,4,10,18,40,70,100, since its thresholds lie beyond 20].",
)
@click.option(
    "--standard",
    type=click.Choice(STANDARDS),
    default=None,
    help="What each comparison is judged against: direct, the true environment touched "
    "through the same handle with no link, or raw, raw's rendering through the link (the "
    "paper's standard). [raw for iDS and eDS, whose table is the paper's; direct for every "
    "other codec]",
)
@click.option(
    "--mm-priming/--no-mm-priming",
    default=True,
    show_default=True,
    help="mm only: one whole press before each judged 2 s, so a stimulus starts with the model "
    "a connected link carries (--no-mm-priming: every first contact blind).",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
@click.option(
    "--plot",
    type=click.Path(path_type=Path),
    default=None,
    help="Draw psychometric functions (Fig. 10) and thresholds (Fig. 11) to a PNG.",
)
def perceive(
    codec: str | None,
    env: str | None,
    delay_ms: float,
    participants: int,
    trials: int,
    seed: int,
    b_n_s_per_m: float,
    wave_filter_hz: float,
    press_rate_hz: tuple[float, float],
    phases: int,
    noise_scale: float,
    vibration_margin_db: float,
    loss_both_ways: bool,
    do_calibrate: bool,
    jobs: int | None,
    mm_added_compliance_mm_per_n: float,
    levels_text: str | None,
    standard: str | None,
    mm_priming: bool,
    as_json: bool,
    plot: Path | None,
) -> None:
    """Estimate perceptual detection thresholds CR_DT with a model observer.

    Runs the paper's 2IFC experiment (§V) on the simulator: each trial presents the raw system
    and the codec at one CR of 1, 2, 4, 7, 10, 15, 20 in random order, as 2 s explorations by a
    simulated participant; a model observer whose parameters all come from the literature
    (docs/perceive.md) judges which felt more compliant from the loading-phase stiffness, the
    contact's hysteresis and the handle's vibration against the Pacinian threshold, and the
    table says which cue drives each threshold. A cumulative Gaussian is fitted per participant
    (psignifit; pip install 'hapnet[perceive]'), and CR_DT = F⁻¹(0.75) and
    σ_DT = F⁻¹(0.92) − CR_DT are averaged over the cohort. Without --codec and --env: the
    paper's six conditions, beside the paper's values.

    Every level is also judged two-sided ("which one is different"), and the pooled P(correct)
    of both questions is printed per level: a comparison that feels stiffer than its standard
    is a difference the paper's question cannot score. For codecs other than iDS and eDS the
    standard is the true environment (--standard direct) unless --standard raw is given.
    """
    start = time.perf_counter()
    try:
        config = ExperimentConfig(
            participants=participants,
            trials=trials,
            seed=seed,
            delay_ms=delay_ms,
            b_n_s_per_m=b_n_s_per_m,
            wave_filter_hz=wave_filter_hz,
            press_rate_hz=press_rate_hz,
            phases=phases,
            levels_cr=_levels(levels_text, codec),
            mm_added_compliance_mm_per_n=mm_added_compliance_mm_per_n,
            standard=standard or _default_standard(codec),
            mm_priming=mm_priming,
        )
        params = ObserverParams(
            noise_scale=noise_scale,
            vibration_margin_db=vibration_margin_db,
            loss_both_ways=loss_both_ways,
        )
        workers = _workers(jobs)
        require_psignifit()  # before minutes of stimuli, not after
        if do_calibrate:
            _calibrate(config, params, as_json, workers)
            return
        conditions = _conditions(codec, env)
        progress = Progress(len(conditions) * config.stimuli_per_condition, "stimuli")
        try:
            results = run_conditions(conditions, config, params, progress, workers)
        finally:
            progress.close()
    except HapnetError as exc:
        raise command_error(exc) from exc
    wall_s = time.perf_counter() - start
    if plot is not None:
        save_plot(lambda plt: _draw(results, plt), plot)
    if as_json:
        click.echo(json.dumps(to_json(perceive_result(config, params, results, wall_s))))
        return
    click.echo(format_table(results, params))
    click.echo(f"{len(conditions)} condition(s) in {wall_s:.0f} s")


def _draw(results: list[ConditionResult], plt: Any) -> Any:
    from hapnet.perceive.plot import draw_perceive

    return draw_perceive(results, plt)


def _workers(jobs: int | None) -> int:
    if jobs is None:
        return os.cpu_count() or 1
    if not 1 <= jobs <= 256:
        raise ConfigError("jobs", jobs, "an integer from 1 to 256")
    return jobs


def _calibrate(
    config: ExperimentConfig, params: ObserverParams, as_json: bool, workers: int
) -> None:
    codec, env, target = CALIBRATION_ANCHOR
    progress = Progress(config.stimuli_per_condition, "stimuli")
    try:
        stimuli = collect(codec, env, config, progress, workers=workers)
    finally:
        progress.close()
    scale, result = calibrate(stimuli, target, params)
    mean, se = result.threshold
    if as_json:
        calibration = CalibrationResult(scale, Anchor(codec, env, target), outcome(result))
        click.echo(json.dumps(to_json(calibration)))
        return
    click.echo(
        f"noise scale s = {scale:.4f} puts {codec} {env} at CR_DT {mean:.2f} ± {se:.2f} "
        f"(the paper: {target}). A sensitivity analysis: the model's s is 1, from the "
        "literature; an s far from 1 says how far the rest of the model is from the paper."
    )
