"""The experiment machinery: a known observer recovered, raw against raw at chance on the real
closed loop, batching that changes nothing, and a fixed seed that gives the same table twice."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import hapnet.perceive.stimuli as stimuli_module
from hapnet.errors import ConfigError
from hapnet.perceive.cohort import explorations, make_cohort
from hapnet.perceive.experiment import (
    ExperimentConfig,
    collect,
    judge,
    paper_checks,
    run_conditions,
)
from hapnet.perceive.fit import fit_2afc_ml
from hapnet.perceive.observer import SyntheticObserver
from hapnet.perceive.stimuli import DIRECT, Cues, Rig, present
from hapnet.plant.environment import Environment, environment
from hapnet.sim.loop import SimConfig


def blank(codec: str, k: int, env: Environment, batch: object, lag: int) -> Cues:
    """A presenter that runs nothing: the synthetic observer ignores the cues."""
    n = batch.channels  # type: ignore[attr-defined]
    zeros = np.zeros(n)
    return Cues(np.full(n, 4.0), zeros, zeros, zeros, zeros, True, True)


def test_a_synthetic_observer_is_recovered() -> None:
    config = ExperimentConfig(participants=6, trials=300, seed=5)
    stimuli = collect("eds", "medium", config, presenter=blank)
    result = judge(stimuli, SyntheticObserver(threshold=8.0, sigma=3.0))
    mean, se = result.threshold
    sigma, _ = result.sigma
    assert mean == pytest.approx(8.0, abs=max(3 * se, 0.3))
    assert sigma == pytest.approx(0.9945 * 3.0, abs=0.8)
    for person in result.participants:
        assert person.fit.threshold_cr == pytest.approx(8.0, abs=1.5)


def test_the_2ifc_record_follows_the_random_order() -> None:
    config = ExperimentConfig(participants=2, trials=200, seed=1)
    result = judge(collect("ids", "rigid", config, presenter=blank), SyntheticObserver(100.0, 1.0))
    # An observer at chance everywhere: about half the answers say "the second".
    for person in result.participants:
        assert all(abs(s / person.trials - 0.5) < 0.15 for s in person.second_chosen)
        assert all(abs(c / person.trials - 0.5) < 0.15 for c in person.correct)


def test_raw_against_raw_sits_at_chance_on_the_closed_loop() -> None:
    config = ExperimentConfig(participants=3, trials=40, levels_cr=(1, 2, 4), seed=2)
    result = judge(collect("raw", "medium", config))
    correct = sum(sum(p.correct) for p in result.participants)
    total = sum(p.trials * len(p.correct) for p in result.participants)
    # 360 trials: binomial standard error 0.026; allow 3 of them.
    assert abs(correct / total - 0.5) < 0.08
    assert result.passive and result.stable


def test_batching_does_not_change_a_stimulus(monkeypatch: pytest.MonkeyPatch) -> None:
    people = make_cohort(2, seed=0)
    env = environment("rigid")
    batch = explorations(people, [(0, 0, 0, 1), (1, 0, 1, 1), (0, 3, 2, 0)], env.wall_m, seed=0)
    whole = present("eds", 10, env, batch)
    monkeypatch.setattr(stimuli_module, "MAX_BATCH", 1)
    one_by_one = present("eds", 10, env, batch)
    # Equal up to float rounding: numpy's SIMD loops may round the last bit differently for
    # arrays of different lengths.
    np.testing.assert_allclose(
        whole.compliance_mm_per_n, one_by_one.compliance_mm_per_n, rtol=1e-12
    )
    for name in ("hysteresis_n_s_per_m", "vibration_um", "ripple_n"):
        np.testing.assert_allclose(getattr(whole, name), getattr(one_by_one, name), rtol=1e-12)


def test_a_fixed_seed_gives_the_same_table_twice() -> None:
    # One frame phase: the machinery under test does not depend on it (phases have their own).
    config = ExperimentConfig(participants=2, trials=2, levels_cr=(1, 7, 20), seed=11, phases=1)
    tables = [
        json.dumps([r.to_json() for r in run_conditions([("eds", "soft")], config)])
        for _ in range(2)
    ]
    assert tables[0] == tables[1]
    other = ExperimentConfig(participants=2, trials=2, levels_cr=(1, 7, 20), seed=12, phases=1)
    assert json.dumps([r.to_json() for r in run_conditions([("eds", "soft")], other)]) != tables[0]


def test_paper_checks_read_the_orderings() -> None:
    config = ExperimentConfig(participants=4, trials=200, seed=3)
    by_threshold = {"rigid": 4.0, "medium": 9.0, "soft": 15.0}
    results = [
        judge(
            collect(c, e, config, presenter=blank),
            SyntheticObserver(t + (c == "eds"), 2.0),
            fit_function=fit_2afc_ml,  # the checks' logic, not psignifit's (tested apart)
            two_sided_fit=False,  # the paper's checks read the one-sided thresholds only
        )
        for c in ("ids", "eds")
        for e, t in by_threshold.items()
    ]
    checks = {c["claim"]: c["holds"] for c in paper_checks(results)}
    assert checks["iDS < eDS in medium"] is True
    assert checks["ids: rigid and medium < soft"] is True
    assert checks["ids: rigid ≈ medium"] is False
    # The targets: iDS rigid at 4 is −12 % of 4.56, eDS medium at 10 is +8 % of 9.23.
    assert checks["iDS rigid CR_DT within 35 % of 4.56"] is True
    assert checks["eDS medium CR_DT within 35 % of 9.23"] is True
    assert checks["eds: soft not easier to detect than rigid"] is True
    far = [
        judge(
            collect(c, "medium", config, presenter=blank),
            SyntheticObserver(20.0, 2.0),
            fit_function=fit_2afc_ml,
            two_sided_fit=False,
        )
        for c in ("ids", "eds")
    ]
    far_checks = {c["claim"]: c["holds"] for c in paper_checks(far)}
    assert far_checks["eDS medium CR_DT within 35 % of 9.23"] is False


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("participants", {"participants": 0}),
        ("trials", {"trials": 0}),
        ("delay_ms", {"delay_ms": -1.0}),
        ("levels_cr", {"levels_cr": (1, 2)}),
        ("spread", {"spread": 1.5}),
        ("b_n_s_per_m", {"b_n_s_per_m": 0.0}),
        ("wave_filter_hz", {"wave_filter_hz": -5.0}),
        ("press_rate_hz", {"press_rate_hz": (1.5, 0.5)}),
        ("phases", {"phases": 0}),
        ("standard", {"standard": "truth"}),
    ],
)
def test_bad_config_names_the_field(field: str, kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match=field):
        ExperimentConfig(**kwargs)  # type: ignore[arg-type]


class ContraryObserver(SyntheticObserver):
    """Names the standard as the more compliant one above CR 7: a comparison that felt stiffer."""

    def picks_comparison(self, level_cr, standard, comparison, template, rng):  # type: ignore[no-untyped-def]
        picks = super().picks_comparison(level_cr, standard, comparison, template, rng)
        return picks if level_cr <= 7 else np.zeros_like(picks)


def test_below_chance_levels_are_flagged() -> None:
    config = ExperimentConfig(participants=3, trials=50, seed=4)
    result = judge(collect("edslin", "soft", config, presenter=blank), ContraryObserver(4.0, 1.0))
    assert result.below_chance == (10, 15, 20)
    assert result.to_json()["below_chance_cr"] == [10, 15, 20]


def test_the_paper_is_checked_only_without_delay() -> None:
    results = [
        judge(collect("eds", "medium", config, presenter=blank), SyntheticObserver(9.0, 2.0))
        for config in (
            ExperimentConfig(participants=2, trials=40),
            ExperimentConfig(participants=2, trials=40, delay_ms=20.0),
        )
    ]
    assert paper_checks(results[:1]) and paper_checks(results[1:]) == []


def test_thresholds_below_the_grid_are_counted() -> None:
    config = ExperimentConfig(participants=3, trials=200, seed=6)
    result = judge(collect("eds", "soft", config, presenter=blank), SyntheticObserver(-3.0, 1.0))
    assert result.below_grid == 3 and result.beyond_grid == 0


def recording(seen: list[tuple[str, int, int, int]]):  # type: ignore[no-untyped-def]
    """A presenter that records what it is asked to run and returns cues naming each stimulus:
    its compliance is its (participant, trial) code, so the order can be checked after."""

    def present(codec: str, k: int, env: Environment, batch: object, lag: int) -> Cues:
        n = batch.channels  # type: ignore[attr-defined]
        seen.append((codec, k, lag, n))
        # explorations() puts the intended depth in intent.high_m: unique per stimulus.
        depth = batch.intent.high_m.copy()  # type: ignore[attr-defined]
        zeros = np.zeros(n)
        return Cues(depth, zeros, zeros, zeros, zeros, True, True)

    return present


def test_trials_are_spread_over_frame_phases_and_put_back_in_order() -> None:
    config = ExperimentConfig(participants=3, trials=8, levels_cr=(1, 4, 10), phases=4, seed=2)
    seen: list[tuple[str, int, int, int]] = []
    stimuli = collect("eds", "medium", config, presenter=recording(seen))
    comparisons = [(k, lag, n) for codec, k, lag, n in seen if codec == "eds"]
    # k = 1 has no phase to spread; k = 4 and 10 get lags ⌊phase·k/4⌋, 3 × 8 / 4 = 6 trials each.
    assert comparisons == [
        (1, 0, 24),
        (4, 0, 6), (4, 1, 6), (4, 2, 6), (4, 3, 6),
        (10, 0, 6), (10, 2, 6), (10, 5, 6), (10, 7, 6),
    ]  # fmt: skip
    standards = [(k, lag, n) for codec, k, lag, n in seen if codec == "raw"]
    assert standards == [(1, 0, 24)] * 3
    # Reassembled participant-major, exactly as one unsplit batch would have been.
    unsplit = collect(
        "eds", "medium", dataclasses.replace(config, phases=1), presenter=recording([])
    )
    for level in range(3):
        np.testing.assert_array_equal(
            stimuli.comparisons[level].compliance_mm_per_n,
            unsplit.comparisons[level].compliance_mm_per_n,
        )


def test_workers_do_not_change_the_stimuli() -> None:
    config = ExperimentConfig(participants=2, trials=2, levels_cr=(1, 4, 10), seed=3)
    one = collect("ids", "rigid", config, workers=1)
    two = collect("ids", "rigid", config, workers=2)
    for a, b in zip(
        (*one.standards, *one.comparisons), (*two.standards, *two.comparisons), strict=True
    ):
        for name in ("compliance_mm_per_n", "hysteresis_n_s_per_m", "vibration_um", "ripple_n"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_the_rig_parameters_reach_the_closed_loop() -> None:
    """b and the wave filter are inputs that reach the loop: b changes the displayed compliance,
    and without the filter the raw standard rings (the 250 Hz quarter-wave resonance). The raw
    standard's stimuli alone, through ``present`` as ``collect`` runs them."""
    env = environment("medium")
    people = make_cohort(1, seed=1)
    batch = explorations(people, [(0, 0, t, 0) for t in range(2)], env.wall_m, seed=1)

    def standard(b_n_s_per_m: float = 40.0, wave_filter_hz: float = 100.0) -> Cues:
        return present("raw", 1, env, batch, Rig(b_n_s_per_m, wave_filter_hz))

    low_b = standard(b_n_s_per_m=20.0).compliance_mm_per_n.mean()
    high_b = standard(b_n_s_per_m=80.0).compliance_mm_per_n.mean()
    assert abs(low_b - high_b) > 0.2
    filtered = standard(wave_filter_hz=100.0).ripple_n.mean()
    ringing = standard(wave_filter_hz=0.0).ripple_n.mean()
    assert ringing > 5 * filtered


@pytest.mark.parametrize("codec", ["edsev", "edslin", "db", "dbp"])
def test_event_codec_trials_are_independent_stimuli(
    codec: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A batch runs an event codec per trial (a bank): each stimulus is what it is alone, not
    driven by the other trials' events (before the bank, one shared encoder sent a frame for
    every trial whenever any trial triggered)."""
    people = make_cohort(3, seed=0)
    env = environment("medium")
    keys = [(0, 0, 0, 1), (1, 4, 1, 1), (2, 6, 2, 1)]
    batch = explorations(people, keys, env.wall_m, seed=0)
    together = present(codec, 10, env, batch)
    monkeypatch.setattr(stimuli_module, "MAX_BATCH", 1)
    apart = present(codec, 10, env, batch)
    for name in ("compliance_mm_per_n", "hysteresis_n_s_per_m", "vibration_um", "ripple_n"):
        np.testing.assert_allclose(getattr(together, name), getattr(apart, name), rtol=1e-12)


def test_the_number_of_workers_does_not_change_the_results() -> None:
    """Stimuli and the judging of several conditions over processes: the same table as in one."""
    config = ExperimentConfig(participants=2, trials=2, levels_cr=(1, 7, 20), seed=4, phases=1)
    conditions = [("ids", "rigid"), ("eds", "rigid")]
    tables = [
        json.dumps([r.to_json() for r in run_conditions(conditions, config, workers=w)])
        for w in (1, 2)
    ]
    assert tables[0] == tables[1]


def test_only_framed_codecs_spread_over_phases() -> None:
    config = ExperimentConfig(phases=4)
    assert config.lags("eds", 10) == (0, 2, 5, 7)
    assert config.lags("edsev", 3) == (0, 0, 1, 2)
    assert config.lags("raw", 1) == config.lags("eds", 1) == (0,)
    assert config.lags("db", 10) == (0,), "the deadband's k is a threshold: no frames to phase"


def test_the_standard_chosen_is_what_the_standards_run() -> None:
    """``direct`` standards are the true environment's stimuli, ``raw`` ones raw's; a cache of
    standards never serves one for the other."""
    seen: list[tuple[str, int]] = []

    def spy(codec: str, k: int, env: Environment, batch: object, lag: int) -> Cues:
        seen.append((codec, k))
        return blank(codec, k, env, batch, lag)

    cache: dict[str, tuple[Cues, ...]] = {}
    for standard in ("direct", "raw"):
        config = ExperimentConfig(participants=2, trials=4, levels_cr=(1, 4, 10), standard=standard)
        collect("eds", "medium", config, standards=cache, presenter=spy)
    assert seen.count(("direct", 1)) == 3 and seen.count(("raw", 1)) == 3
    assert len(cache) == 2


def test_the_paper_is_checked_only_against_its_raw_standard() -> None:
    results = [
        judge(collect("eds", "medium", config, presenter=blank), SyntheticObserver(9.0, 2.0))
        for config in (
            ExperimentConfig(participants=2, trials=40),
            ExperimentConfig(participants=2, trials=40, standard="direct"),
        )
    ]
    assert paper_checks(results[:1]) and paper_checks(results[1:]) == []
    assert results[1].to_json()["paper_cr_dt"] is None
    assert results[0].to_json()["paper_cr_dt"] == {"relation": "=", "value": 9.23}


def test_both_questions_are_recorded_per_level() -> None:
    config = ExperimentConfig(participants=3, trials=200, seed=6)
    result = judge(collect("eds", "soft", config, presenter=blank), SyntheticObserver(6.0, 2.0))
    one, two = result.pooled(), result.pooled(two_sided=True)
    assert len(one) == len(two) == len(config.levels_cr)
    assert one[0] == pytest.approx(0.5, abs=0.06) and one[-1] > 0.9
    assert two[-1] > 0.9
    mean, _ = result.two_sided_threshold
    assert mean == pytest.approx(6.0, abs=1.0)
    out = result.to_json()
    assert out["p_correct_two_sided"] == list(two) and out["standard"] == "raw"


def test_a_priming_press_leaves_the_judged_stimulus_where_it_was() -> None:
    """The priming press is one whole period of each exploration's intent, so the judged 2 s
    start near rest at the low point as an unprimed stimulus does: for raw, which keeps nothing
    across contacts, the compliance read differs by at most 1.3 % on these six and the peak
    force by 5.3 % (the arm has not quite settled after one press, and the wave link's position
    offset has moved; measured at the cohort's 0.3-1.3 Hz). A window off by any part of a
    period would move the press itself: the tick count of the priming is checked exactly."""
    people = make_cohort(3, seed=0)
    env = environment("medium")
    keys = [(p, 0, t, 1) for p in range(3) for t in range(2)]
    batch = explorations(people, keys, env.wall_m, seed=0)
    config = SimConfig(codec="raw", k=1, env=env, seconds=stimuli_module.STIMULUS_S)
    plain = stimuli_module._run(config, batch, 0, priming=False)
    primed = stimuli_module._run(config, batch, 0, priming=True)
    np.testing.assert_allclose(primed.compliance_mm_per_n, plain.compliance_mm_per_n, rtol=0.05)
    np.testing.assert_allclose(primed.peak_force_n, plain.peak_force_n, rtol=0.10)
    periods = stimuli_module._priming_ticks(batch, 1e-3)
    np.testing.assert_array_equal(periods, np.rint(1e3 / batch.intent.rate_hz))


def test_a_raw_standard_is_not_served_to_another_rig() -> None:
    """A cache of standards keys raw's by the rig they ran through (a delayed raw is another
    standard); the true environment's serve every rig."""
    seen: list[str] = []

    def spy(codec: str, k: int, env: Environment, batch: object, lag: int) -> Cues:
        seen.append(codec)
        return blank(codec, k, env, batch, lag)

    for standard in ("raw", "direct"):
        cache: dict[str, tuple[Cues, ...]] = {}
        for delay_ms in (0.0, 20.0):
            config = ExperimentConfig(
                participants=2, trials=4, levels_cr=(1, 2, 3), delay_ms=delay_ms, standard=standard
            )
            collect("eds", "medium", config, standards=cache, presenter=spy)
        assert len(cache) == (2 if standard == "raw" else 1)
    assert seen.count("raw") == 6 and seen.count("direct") == 3


def test_a_delayed_link_reads_the_attached_spring_softer_than_the_truth() -> None:
    """The delay tests' spring (D1): the true environment reads its own 4 mm/N, raw through the
    link a little more, and more with 40 ms each way (a wave line's delay holds motion as
    compliance); every stimulus passive and stable."""
    env = environment("spring")
    batch = explorations(make_cohort(2, seed=0), [(p, 0, 0, 0) for p in range(2)], 0.0, seed=0)
    truth = present(DIRECT, 1, env, batch)
    assert truth.compliance_mm_per_n.mean() == pytest.approx(4.0, rel=0.03)
    reads = []
    for delay_ms in (0.0, 40.0):
        cues = present("raw", 1, env, batch, Rig(delay_ms=delay_ms))
        assert cues.passive and cues.stable
        reads.append(float(cues.compliance_mm_per_n.mean()))
    assert truth.compliance_mm_per_n.mean() < reads[0] < reads[1]
