"""Nonlinear-in-the-loop selection and refinement (issue 13, items 3, 4 and 7).

The references are brute force: every candidate scenario simulated on its own, its statistics
taken with NumPy's percentile, the objective's rule applied by hand.
"""

from dataclasses import replace

import numpy as np
import pytest

from bluerov_cli import tuning
from bluerov_cli.selection import (
    RefineCost,
    check_gains,
    experiment_scenarios,
    linear_candidates,
    nonlinear_selection,
    refine,
    sample_statistic,
)
from bluerov_cli.simulate import simulate

SAMPLES = 3
DURATION_S = 30.0

LINEAR_GRID = tuning.Objective("small-grid", rise_time_max_s=1.5, bandwidth_grid=(0.8, 2.4, 3),
                               phase_margin_grid=(60.0, 75.0, 2))
"""A 3 x 2 grid; on the base case every surge point and four yaw points (alpha 0.25) meet it."""

NONLINEAR = tuning.Objective("split", rise_time_max_s=5.0, overshoot_max_pct=55.0)
"""Bounds that split the candidates on the nonlinear model over 30 s: in surge the overshoot
(45-70 %), in yaw the rise time (4.7 s to never)."""


@pytest.fixture(scope="module")
def candidates(base_case):
    plants = tuning.case_plants(base_case)
    surge = tuning.grid_search(plants["surge"], LINEAR_GRID)
    yaw = tuning.grid_search(plants["yaw"], LINEAR_GRID, alpha=0.25)
    return {"surge": linear_candidates(surge), "yaw": linear_candidates(yaw)}


@pytest.fixture(scope="module")
def base(base_case, candidates):
    """The base case's scenario with the second surge candidate as the 'linear choice'."""
    gains = replace(base_case.gains, surge=candidates["surge"][1].gains)
    return base_case.scenarios(gains)[0]


@pytest.fixture(scope="module")
def selection(base, candidates):
    """Chunks of 7 scenarios: chunk boundaries fall inside candidates' sets of samples."""
    return nonlinear_selection(base, candidates, NONLINEAR, samples=SAMPLES,
                               duration_s=DURATION_S, batch_size=7)


def one_by_one(base, axis, candidate):
    """Metrics of ``axis`` for each sample of ``candidate``, each scenario simulated alone."""
    rows = []
    for s in range(SAMPLES):
        scenario = replace(base, gains=replace(base.gains, **{axis: candidate.gains}),
                           duration_s=DURATION_S, index=s, sample=s)
        rows.append({k: float(v[0]) for k, v in simulate([scenario]).axis_metrics()[axis].items()})
    return {key: np.array([r[key] for r in rows]) for key in rows[0]}


def test_linear_candidates_are_the_grid_points_meeting_the_objective(candidates):
    assert len(candidates["surge"]) == 6
    assert len(candidates["yaw"]) == 4
    for c in candidates["yaw"]:
        assert c.record["meets_objective"]
        assert (c.gains.kp, c.gains.ki) == (c.record["kp"], c.record["ki"])


def test_the_choice_is_the_brute_force_choice(base, candidates, selection):
    """Each candidate simulated one by one, p95 by NumPy, bounds and max-Ki rule by hand."""
    for axis, designs in candidates.items():
        reference = [one_by_one(base, axis, c) for c in designs]
        passing = []
        for k, metrics in enumerate(reference):
            # batch equals loop (chunked batch against one scenario at a time)
            for key, values in metrics.items():
                np.testing.assert_allclose(selection.axes[axis].metrics[key][k], values,
                                           rtol=1e-12, atol=0)
            rise, overshoot = metrics["rise_time_s"], metrics["overshoot_pct"]
            if np.all(np.isfinite(rise)):
                assert selection.axes[axis].statistics["rise_time_s"][k] == pytest.approx(
                    np.percentile(rise, 95), rel=1e-12)
            if np.all(np.isfinite(rise)) and np.percentile(rise, 95) <= 5.0 \
                    and np.percentile(overshoot, 95) <= 55.0:
                passing.append(k)
        assert selection.axes[axis].passes.tolist() == [k in passing for k in range(len(designs))]
        best = max(passing, key=lambda k: designs[k].gains.ki)
        assert selection.axes[axis].chosen == best
    # The test can tell: some pass and some fail, and the largest Ki overall does not pass.
    surge = selection.axes["surge"]
    assert 0 < surge.passes.sum() < len(surge.candidates)
    assert not surge.passes[np.argmax([c.gains.ki for c in surge.candidates])]
    assert selection.n_simulated == SAMPLES * (6 + 4)
    assert selection.met


def test_the_choice_does_not_depend_on_the_candidates_order(base, candidates, selection):
    backwards = {axis: designs[::-1] for axis, designs in candidates.items()}
    result = nonlinear_selection(base, backwards, NONLINEAR, samples=SAMPLES,
                                 duration_s=DURATION_S)
    for axis in candidates:
        assert result.axes[axis].chosen_gains == selection.axes[axis].chosen_gains


def test_chosen_gains_replace_only_their_axes(base, selection):
    gains = selection.gains
    assert gains.surge == selection.axes["surge"].chosen_gains
    assert gains.yaw == selection.axes["yaw"].chosen_gains
    assert gains.sway == base.gains.sway
    assert selection.axes["surge"].linear_choice == 1
    assert selection.axes["yaw"].linear_choice is None


def test_check_of_a_gain_set_sees_the_draws_of_the_selection(base, selection):
    """The base gains are the surge candidate 'linear_choice', and the base gains with the
    chosen surge design its chosen candidate: the same scenarios, the same numbers and
    verdicts. (The chosen set as a whole is not asserted to meet the bounds: each candidate
    runs with the other axes at the base gains, and the chosen yaw design moves the surge
    response; `tune` checks the set as a whole and refines an axis it misses.)"""
    check = check_gains(base, base.gains, NONLINEAR, samples=SAMPLES, duration_s=DURATION_S)
    surge = selection.axes["surge"]
    for key, values in check.metrics["surge"].items():
        np.testing.assert_array_equal(values, surge.metrics[key][surge.linear_choice])
    assert check.violations["surge"] == surge.violations[surge.linear_choice]
    alone = check_gains(base, replace(base.gains, surge=surge.chosen_gains), NONLINEAR,
                        samples=SAMPLES, duration_s=DURATION_S)
    for key, values in alone.metrics["surge"].items():
        np.testing.assert_array_equal(values, surge.metrics[key][surge.chosen])
    assert alone.violations["surge"] == surge.violations[surge.chosen]
    assert check.statistics["surge"]["iae"] == pytest.approx(
        np.percentile(check.metrics["surge"]["iae"], 95), rel=1e-12)


def test_min_rise_time_rule_picks_the_fastest_passing_candidate(base, candidates):
    objective = replace(NONLINEAR, select="min-rise-time")
    result = nonlinear_selection(base, {"yaw": candidates["yaw"]}, objective, samples=SAMPLES,
                                 duration_s=DURATION_S)
    yaw = result.axes["yaw"]
    rise = yaw.statistics["rise_time_s"]
    passing = np.flatnonzero(yaw.passes)
    assert yaw.chosen == passing[np.argmin(rise[passing])]
    assert list(result.axes) == ["yaw"]


def test_common_random_numbers(base, candidates):
    """Every candidate meets the same current and noise in sample s: identical candidates give
    identical metrics, sample by sample, and every scenario of sample s has stream s."""
    twin = candidates["surge"][0]
    result = nonlinear_selection(base, {"surge": [twin, twin]}, NONLINEAR, samples=SAMPLES,
                                 duration_s=DURATION_S)
    metrics = result.axes["surge"].metrics
    for values in metrics.values():
        np.testing.assert_array_equal(values[0], values[1])
    # ... while the samples themselves differ (the draws do).
    assert len(set(metrics["iae"][0])) == SAMPLES
    gain_sets = [base.gains, replace(base.gains, surge=twin.gains)]
    scenarios = experiment_scenarios(base, gain_sets, SAMPLES, DURATION_S)
    assert [sc.index for sc in scenarios] == [0, 1, 2, 0, 1, 2]
    assert {(sc.current, sc.noise_sigma, sc.seed) for sc in scenarios} == \
        {(base.current, base.noise_sigma, base.seed)}


def test_no_passing_design_says_which_bound_and_how_far(base, candidates, selection):
    impossible = replace(NONLINEAR, rise_time_max_s=0.1)
    result = nonlinear_selection(base, {"surge": candidates["surge"]}, impossible,
                                 samples=SAMPLES, duration_s=DURATION_S)
    surge = result.axes["surge"]
    assert surge.chosen is None and not result.met
    (shortfall,) = result.shortfalls()["surge"]
    assert shortfall.metric == "rise_time_s" and shortfall.n_meeting == 0
    best = np.min(selection.axes["surge"].statistics["rise_time_s"])
    assert shortfall.best == best
    assert shortfall.excess == pytest.approx(best - 0.1)
    assert "no candidate meets it" in shortfall.describe()
    assert result.gains.surge == base.gains.surge  # nothing chosen: the linear choice stays


def test_bounds_met_apart_but_not_together(base, candidates, selection):
    """Overshoot favours the slow surge designs and rise time the fast ones."""
    stats = selection.axes["surge"].statistics
    rise_bound = float(np.sort(stats["rise_time_s"])[1])  # the two fastest designs meet it
    fast = np.argsort(stats["rise_time_s"])[:2]
    overshoot_bound = float(np.min(stats["overshoot_pct"][fast])) - 1.0
    objective = replace(NONLINEAR, rise_time_max_s=rise_bound, overshoot_max_pct=overshoot_bound)
    result = nonlinear_selection(base, {"surge": candidates["surge"]}, objective,
                                 samples=SAMPLES, duration_s=DURATION_S)
    shortfalls = result.shortfalls()["surge"]
    assert [s.metric for s in shortfalls] == ["rise_time_s", "overshoot_pct"]
    assert all(s.n_meeting > 0 for s in shortfalls)


def test_sample_statistic_matches_numpy_and_keeps_infinity():
    values = np.random.default_rng(3).normal(size=(4, 16))
    np.testing.assert_allclose(sample_statistic(values, "p95"), np.percentile(values, 95, axis=1),
                               rtol=1e-14)
    np.testing.assert_allclose(sample_statistic(values, "median"), np.median(values, axis=1),
                               rtol=1e-14)
    # [1, 2, 3, inf]: the 95th percentile lies between 3 and inf (position 2.85), the median
    # between 2 and 3; with 21 samples of which one is inf it is exactly the 20th value.
    assert sample_statistic([1.0, 2.0, 3.0, np.inf], "p95") == np.inf
    assert sample_statistic([1.0, 2.0, 3.0, np.inf], "median") == 2.5
    assert sample_statistic([1.0] * 20 + [np.inf], "p95") == 1.0
    assert sample_statistic([np.inf] * 3, "p95") == np.inf
    assert np.isnan(sample_statistic([1.0, np.nan, 2.0], "p95"))
    assert sample_statistic([1.0, np.inf], "max") == np.inf


@pytest.mark.parametrize("bad", [{"samples": 0}, {"statistic": "p90"}, {"duration_s": 0.1}])
def test_bad_settings_are_refused(base, candidates, bad):
    with pytest.raises(ValueError):
        nonlinear_selection(base, candidates, NONLINEAR, **bad)


def test_unknown_axis_and_empty_candidates_are_refused(base, candidates):
    with pytest.raises(ValueError, match="unknown axes"):
        nonlinear_selection(base, {"heave": candidates["surge"]}, NONLINEAR)
    with pytest.raises(ValueError, match="no candidates"):
        nonlinear_selection(base, {"surge": []}, NONLINEAR)


# --- refinement -----------------------------------------------------------------------------

REFINE = {"samples": 2, "duration_s": 20.0, "popsize": 4, "maxiter": 3}


@pytest.fixture(scope="module")
def refined(base):
    return refine(base, "surge", NONLINEAR, seed=7, **REFINE)


def test_refinement_is_deterministic_for_a_seed(base, refined):
    again = refine(base, "surge", NONLINEAR, seed=7, **REFINE)
    assert again.gains == refined.gains and again.cost == refined.cost
    other = refine(base, "surge", NONLINEAR, seed=8, **REFINE)
    assert other.gains != refined.gains


def test_refinement_is_never_worse_than_its_start(base, refined):
    assert refined.start == base.gains.surge
    assert refined.cost <= refined.start_cost
    assert refined.cost < refined.start_cost  # this start can be improved: the test can fail
    assert refined.n_simulated == REFINE["samples"] * (1 + 4 * 3 * (refined.generations + 1) + 1)
    # The reported cost is the refined gains' cost, found again in a batch of their own.
    final = {k: np.array([v]) for k, v in refined.statistics.items()}
    start_iae = refined.start_statistics["iae"]
    assert RefineCost().evaluate(final, NONLINEAR, start_iae, 20.0)[0] == refined.cost


def test_refinement_refuses_bad_inputs(base):
    with pytest.raises(ValueError, match="axis"):
        refine(base, "heave", NONLINEAR)
    with pytest.raises(ValueError, match="positive"):
        refine(base, "surge", NONLINEAR, start=replace(base.gains.surge, kd=0.0))
    with pytest.raises(ValueError, match="span"):
        refine(base, "surge", NONLINEAR, span=1.0)



def test_refinement_keeps_what_admissible_refuses_out(base, refined):
    """The unconstrained search above moves Kp; refusing every design but those with the start's
    Kp or less keeps the result there (or at the start), at the cost the start allows."""
    start = base.gains.surge
    assert refined.gains.kp > start.kp  # the constraint below binds: the test can fail
    kept = refine(base, "surge", NONLINEAR, seed=7, admissible=lambda g: g.kp <= start.kp,
                  **REFINE)
    assert kept.gains.kp <= start.kp
    assert kept.start_cost >= kept.cost >= refined.cost
    nothing = refine(base, "surge", NONLINEAR, seed=7, admissible=lambda g: False, **REFINE)
    assert nothing.gains == start and nothing.cost == nothing.start_cost


def test_an_envelope_cycles_the_samples_through_its_conditions(base):
    """Sample s runs under envelope[s % K] with stream base.index + s; the gains are the set's."""
    from bluerov_cli.environment import CurrentModel

    envelope = [replace(base, current=CurrentModel(speed, 30.0, 0.1)) for speed in (0.5, 1.5)]
    gains = replace(base.gains, name="other")
    scenarios = experiment_scenarios(base, [gains], 5, 20.0, envelope)
    assert [sc.current.speed_mps for sc in scenarios] == [0.5, 1.5, 0.5, 1.5, 0.5]
    assert [sc.index for sc in scenarios] == [base.index + s for s in range(5)]
    assert all(sc.gains is gains and sc.duration_s == 20.0 for sc in scenarios)
    assert experiment_scenarios(base, [gains], 3, 20.0) == [
        replace(base, gains=gains, duration_s=20.0, index=base.index + s, sample=s)
        for s in range(3)]


# --- set-point weights and re-tuned conditions (issue 13, items 4 and 5) ----------------------

@pytest.fixture(scope="module")
def weighted(base):
    return refine(base, "surge", NONLINEAR, seed=7, setpoint_weights=True, **REFINE)


def test_weighted_refinement_searches_b_and_c_within_0_and_1(base, weighted):
    """Five parameters: the population is 4 x 5; b and c stay in [0, 1]; the start (b = c = 1)
    is in it, so the result is never worse; N and Kb stay the start's."""
    assert weighted.n_simulated == REFINE["samples"] * (1 + 4 * 5 * (weighted.generations + 1)
                                                        + 1)
    assert weighted.cost <= weighted.start_cost
    g = weighted.gains
    assert 0.0 <= g.b <= 1.0 and 0.0 <= g.c <= 1.0
    assert (g.n, g.kb) == (base.gains.surge.n, base.gains.surge.kb)
    again = refine(base, "surge", NONLINEAR, seed=7, setpoint_weights=True, **REFINE)
    assert again.gains == weighted.gains and again.cost == weighted.cost


def test_weighted_refinement_reports_the_cost_of_what_it_returns(base, weighted):
    """The refined b and c run: simulated alone, the design gives the reported statistics."""
    gains = replace(base.gains, surge=weighted.gains)
    check = check_gains(base, gains, NONLINEAR, samples=REFINE["samples"],
                        duration_s=REFINE["duration_s"])
    for key, value in weighted.statistics.items():
        assert check.statistics["surge"][key] == pytest.approx(value, rel=1e-12, nan_ok=True)


def test_a_condition_that_cannot_retune_a_design_fails_it_without_simulating(base, candidates):
    """A tuned condition whose plant admits no re-tuned design: the candidate's metrics are NaN
    (it misses every bound) and none of its scenarios runs; the others are unaffected."""
    from bluerov_cli.errors import InfeasibleDesign
    from bluerov_cli.selection import Condition, gain_set_metrics, runnable

    class Refusing(Condition):
        def gains_for(self, gains):
            return None if gains.surge == candidates["surge"][0].gains else gains

    envelope = [Refusing(base)]
    sets = [replace(base.gains, surge=c.gains) for c in candidates["surge"][:2]]
    assert runnable(sets, envelope).tolist() == [False, True]
    metrics = gain_set_metrics(base, sets, 2, DURATION_S, envelope)
    assert np.all(np.isnan(metrics["surge"]["overshoot_pct"][0]))
    alone = gain_set_metrics(base, sets[1:], 2, DURATION_S)
    np.testing.assert_array_equal(metrics["yaw"]["iae"][1], alone["yaw"]["iae"][0])
    with pytest.raises(InfeasibleDesign):
        experiment_scenarios(base, sets, 2, DURATION_S, envelope)
    chosen = nonlinear_selection(base, {"surge": candidates["surge"][:2]}, NONLINEAR, samples=2,
                                 duration_s=DURATION_S, envelope=envelope)
    assert chosen.n_simulated == 2
    assert chosen.axes["surge"].violations[0]  # NaN misses its bounds


def test_back_calculation_refinement_searches_kb(base):
    """With back-calculation on, Kb is a fourth parameter (log-scaled like the gains): the
    population is 4 x 4, the result never worse than the start, deterministic; a start
    without Kb is refused."""
    windup = replace(base, anti_windup="back-calculation")
    found = refine(windup, "surge", NONLINEAR, seed=7, back_calculation=True, **REFINE)
    assert found.n_simulated == REFINE["samples"] * (1 + 4 * 4 * (found.generations + 1) + 1)
    assert found.cost <= found.start_cost
    start = windup.gains.surge
    assert start.kb / 4.0 <= found.gains.kb <= start.kb * 4.0
    again = refine(windup, "surge", NONLINEAR, seed=7, back_calculation=True, **REFINE)
    assert again.gains == found.gains
    with pytest.raises(ValueError, match="back-calculation gain"):
        refine(windup, "surge", NONLINEAR, start=replace(start, kb=0.0), back_calculation=True)
