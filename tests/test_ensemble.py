"""Seed ensembles: the statistics against closed forms and independent references, and
ensembles flown on the process pool."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.stats import binomtest

from mambo_sim.campaigns.ensemble import (
    Z95,
    Jitter,
    Rate,
    fly_ensemble,
    mcnemar_exact,
    parse_seeds,
    quantiles,
    wilcoxon_paired,
    wilson_interval,
)
from mambo_sim.errors import SweepError
from mambo_sim.run.metrics import tilt_deg
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import load_scenario
from tests.helpers import small_scenario_text

# --- seeds ---------------------------------------------------------------------------------


def test_seed_specs():
    assert parse_seeds("5") == (0, 1, 2, 3, 4)
    assert parse_seeds(1) == (0,)
    assert parse_seeds("3-6") == (3, 4, 5, 6)
    assert parse_seeds(" 7 - 7 ") == (7,)


@pytest.mark.parametrize("bad", ["0", "-3", "5-2", "a", "1,2", "2-", "1.5", ""])
def test_bad_seed_specs_name_the_option(bad):
    with pytest.raises(SweepError, match="--seeds"):
        parse_seeds(bad)


# --- Wilson score interval -----------------------------------------------------------------


def test_z95_is_the_normal_quantile():
    from scipy.stats import norm

    assert abs(Z95 - norm.ppf(0.975)) < 1e-14


@pytest.mark.parametrize("n", [1, 5, 20, 137])
def test_wilson_ends_in_closed_form(n):
    z2 = Z95**2
    # k = 0: the upper end solves p = z^2 (1-p)/n ... -> z^2 / (n + z^2); k = n mirrored
    assert wilson_interval(0, n) == (0.0, pytest.approx(z2 / (n + z2), rel=1e-12))
    assert wilson_interval(n, n) == (pytest.approx(n / (n + z2), rel=1e-12), 1.0)


def test_wilson_half_is_centred():
    # k = n/2: centre exactly 1/2, half-width z sqrt(1/(4n) + z^2/(4n^2)) / (1 + z^2/n)
    n = 20
    lo, hi = wilson_interval(10, n)
    z = Z95
    half = z * math.sqrt(0.25 / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (lo + hi) / 2 == pytest.approx(0.5, abs=1e-15)
    assert (hi - lo) / 2 == pytest.approx(half, rel=1e-12)


@pytest.mark.parametrize("k,n", [(1, 10), (3, 20), (10, 20), (17, 20), (2, 7), (49, 50)])
def test_wilson_against_scipy(k, n):
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-9)
    assert hi == pytest.approx(ref.high, abs=1e-9)
    # mirror symmetry: the interval of the failures is the complement of the successes'
    lo2, hi2 = wilson_interval(n - k, n)
    assert lo2 == pytest.approx(1 - hi, abs=1e-12) and hi2 == pytest.approx(1 - lo, abs=1e-12)


def test_rate_of_flags():
    r = Rate.of([True, False, False, True, False])
    assert (r.k, r.n, r.rate) == (2, 5, 0.4)
    assert r.ci95 == wilson_interval(2, 5)
    assert Rate.of([]).to_json()["rate"] is None


# --- quantiles -----------------------------------------------------------------------------


def test_quantiles_of_0_to_100():
    q = quantiles([*[float(v) for v in range(101)][::-1], None, math.nan])
    # linear interpolation on 101 ordered points: the p-quantile is exactly 100 p
    assert (q.median, q.p05, q.p95, q.min, q.max, q.n) == (50.0, 5.0, 95.0, 0.0, 100.0, 101)


def test_quantiles_interpolate_between_points():
    q = quantiles([0.0, 10.0])  # position p (n - 1) = p between the two
    assert q.p05 == pytest.approx(0.5) and q.p95 == pytest.approx(9.5) and q.median == 5.0
    assert quantiles([None]).n == 0 and math.isnan(quantiles([]).median)


# --- paired tests --------------------------------------------------------------------------


def _two_sided_binomial_half(k: int, n: int) -> float:
    """Exact two-sided p of k in n at 1/2, by hand: 2 P(X <= min(k, n - k)), capped at 1."""
    m = min(k, n - k)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(m + 1)) / 2**n)


def test_mcnemar_exact_by_hand():
    # 20 seeds: a fails on 9, b on 3; a alone on 7, b alone on 1, both on 2
    a = [True] * 7 + [False] + [True] * 2 + [False] * 10
    b = [False] * 7 + [True] + [True] * 2 + [False] * 10
    t = mcnemar_exact(a, b)
    assert (t.n, t.statistic, t.a_better, t.b_better) == (8, 7.0, 1, 7)
    assert t.p_value == pytest.approx(_two_sided_binomial_half(7, 8), rel=1e-12)
    assert t.p_value == pytest.approx(18 / 256, rel=1e-12)  # 2 (C(8,0) + C(8,1)) / 2^8
    assert mcnemar_exact([True, False], [True, False]).p_value == 1.0


def _exact_signed_rank_p(d: list[float]) -> tuple[float, float]:
    """min(W+, W-) and its exact two-sided p, by enumerating all 2^n sign patterns."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1  # no ties in the data below
    w_plus = float(sum(r for r, x in zip(ranks, d, strict=True) if x > 0))
    total = len(d) * (len(d) + 1) / 2
    stat = min(w_plus, total - w_plus)
    count = 0
    for signs in itertools.product((0, 1), repeat=len(d)):
        w = sum(r for r, s in zip(ranks, signs, strict=True) if s)
        count += min(w, total - w) <= stat
    return stat, count / 2 ** len(d)


def test_wilcoxon_against_enumeration():
    a = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30]
    b = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29]
    t = wilcoxon_paired(a, b, metric="m")
    stat, p = _exact_signed_rank_p([x - y for x, y in zip(a, b, strict=True)])
    assert t.statistic == stat == 5.0
    assert t.p_value == pytest.approx(p, rel=1e-12)
    assert t.p_value == pytest.approx(0.0390625, rel=1e-12)  # 20 of 512 patterns
    assert (t.n, t.a_better, t.b_better) == (9, 2, 7)


def test_wilcoxon_drops_unmeasured_pairs_and_handles_no_difference():
    t = wilcoxon_paired([1.0, None, 2.0, math.nan], [1.0, 3.0, 2.0, 4.0])
    assert (t.n, t.p_value, t.a_better, t.b_better) == (2, 1.0, 0, 0)
    with pytest.raises(ValueError, match="pairs"):
        wilcoxon_paired([1.0], [1.0, 2.0])


# --- the camera's tilt ---------------------------------------------------------------------


def test_tilt_is_the_angle_of_body_z_from_vertical():
    # R_zz of the ZYX rotation matrix (scipy) is the cosine of body z to vertical
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    phi, theta, psi = rng.uniform(-1.2, 1.2, (3, 50))
    R = Rotation.from_euler("ZYX", np.column_stack([psi, theta, phi])).as_matrix()
    angle = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1, 1)))
    np.testing.assert_allclose(tilt_deg(phi, theta), angle, rtol=0, atol=1e-9)
    # both axes at 12 deg: 16.908 deg (issue 24's 16.9)
    assert tilt_deg(np.radians(12.0), np.radians(12.0)) == pytest.approx(16.908, abs=0.001)


def test_max_tilt_metrics_from_a_trace():
    sc = load_scenario("long_steps_2m")
    r = simulate(sc, controller="bounded_ude")
    s, c = r.trace.state, r.trace.command
    expect = np.degrees(np.arccos(np.cos(s.phi) * np.cos(s.theta))).max()
    assert r.summary.max_tilt_deg == pytest.approx(expect, rel=1e-12)
    expect_ref = np.nanmax(np.degrees(np.arccos(np.cos(c.phi_r) * np.cos(c.theta_r))))
    assert r.summary.max_tilt_ref_deg == pytest.approx(expect_ref, rel=1e-12)
    # the diagonal leg: both references near the bound tilt the camera past it
    assert r.summary.max_tilt_ref_deg > max(
        r.summary.max_abs_roll_ref_deg, r.summary.max_abs_pitch_ref_deg
    )


# --- failure beyond crash ------------------------------------------------------------------


def test_paper_design_at_yaw_90_fails_without_crashing():
    sc = load_scenario("three_waypoint", overrides=["reference.yaw_deg=90", "initial.yaw_deg=90"])
    from mambo_sim.errors import YawMapWarning

    with pytest.warns(YawMapWarning):
        s = simulate(sc, controller="bounded_ude").summary
    assert s.crashed is False
    assert s.failed is True
    assert s.failure_reason.startswith("diverged at t = ")
    # stopped early: the flight ends within a second of leaving the 5 m radius
    assert s.sim_time_s < sc.duration_s / 2


def test_a_good_flight_does_not_fail_and_a_tight_tolerance_fails_it():
    from mambo_sim.scenario.spec import parse_scenario

    text = small_scenario_text(duration=2.5)

    s = simulate(parse_scenario(text)).summary
    assert (s.failed, s.failure_reason) == (False, None), s.final_position_error_m
    tight = parse_scenario(text, overrides=["judge.position_tolerance_m=1e-6"])
    s2 = simulate(tight).summary
    assert s2.failed and s2.failure_reason.startswith("missed")


# --- flying an ensemble --------------------------------------------------------------------


def _rows(ens):
    return [
        {
            k: v
            for k, v in r.summary.to_json().items()
            if k not in ("wall_time_s", "real_time_factor")
        }
        for r in ens.runs
    ]


@pytest.mark.slow
def test_deterministic_scenario_gives_identical_rows_on_the_pool(tmp_path):
    f = tmp_path / "s.yaml"
    # at 0.6 s the step is not finished: judged with a 0.2 m tolerance, the flight passes
    f.write_text(small_scenario_text("judge: {position_tolerance_m: 0.2}\n", duration=0.6))
    seen = []
    ens = fly_ensemble(
        f,
        parse_seeds("3"),
        workers=2,
        on_flight=lambda run, done, total: seen.append((run.seed, done, total)),
    )
    assert ens.seeds == (0, 1, 2) and [r.seed for r in ens.runs] == [0, 1, 2]
    assert sorted(s for s, _, _ in seen) == [0, 1, 2]
    assert [d for _, d, _ in seen] == [1, 2, 3] and {t for _, _, t in seen} == {3}
    assert all(r.error is None for r in ens.runs)
    rows = _rows(ens)
    assert rows[0] == rows[1] == rows[2]  # no noise, no jitter: the seed changes nothing
    assert ens.failure_rate.k == 0 and ens.crash_rate.ci95 == wilson_interval(0, 3)
    q = ens.metrics()["final_position_error_m"]
    assert q.min == q.max == q.median == rows[0]["final_position_error_m"]
    data = ens.to_json()
    assert data["ensemble"]["n_seeds"] == 3
    assert data["ensemble"]["failure_rate"]["ci95"] == list(wilson_interval(0, 3))
    assert set(data["metrics"]["waypoint_errors_m_1"]) >= {"median", "p05", "p95", "min", "max"}
    assert [r["seed"] for r in data["runs"]] == [0, 1, 2]


def test_jitter_is_drawn_per_seed_from_its_own_stream(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(small_scenario_text(duration=0.3))
    jit = Jitter(position_m=0.01, yaw_deg=1.0)
    a = fly_ensemble(f, (4, 5), jitter=jit, executor="serial")
    b = fly_ensemble(f, (5,), jitter=jit, executor="serial")
    assert a.runs[1].overrides == b.runs[0].overrides  # seed 5's draw, whoever else flies
    assert a.runs[0].overrides != a.runs[1].overrides
    rng = np.random.default_rng(np.random.SeedSequence([5, 0x1_17_7E4]))
    dp = rng.normal(0, 1, 3)
    x = float(0.0 + 0.01 * dp[0])
    assert f"initial.position_m=[{x!r}," in b.runs[0].overrides[1]
    assert _rows(a)[0] != _rows(a)[1]


def test_a_flight_that_raises_is_a_failed_row(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(small_scenario_text(duration=0.3))
    ens = fly_ensemble(f, (0, 1), controller="tests.no_such_module:X", executor="serial")
    assert all(r.summary is None and r.error for r in ens.runs)
    assert ens.failure_rate.k == 2 and ens.crash_rate.k == 2
