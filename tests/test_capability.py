"""DP capability (bluerov_cli.capability, the capability study and command).

Closed forms, derived here:

* Per-axis clip, diagonal vehicle, drag ``d_lin,i U_i + d_quad,i U_i^2`` with ``U_x = U |cos b|``,
  ``U_y = U |sin b|`` (no yaw drag at rest): each axis holds up to the root of
  ``d_quad,i U_i^2 + d_lin,i U_i = F_i``, ``U_i = (-d_lin + sqrt(d_lin^2 + 4 d_quad F)) /
  (2 d_quad)``, so ``U*(b) = min(U_x* / |cos b|, U_y* / |sin b|)``; with ``d_lin = 0`` the speed
  where ``1/2 rho C_D A_i U_i^2`` equals the limit.
* Four thrusters of the vectored frame with equal forward and reverse limit ``F``: the three
  patterns of ArduSub's factors and their product are orthogonal +-1 vectors, so with the yaw
  moment zero the thrusts are ``u_i = s_x,i a + s_y,i b + p_i t`` (``a = X/(4F c45)``, ``b = Y/(4F
  c45)``, ``t`` free along the null space) and ``|u_i| <= F`` for all four sign patterns is
  ``|a| + |b| + |t| <= 1``: the attainable forces are the diamond ``|X|/X_max + |Y|/Y_max <= 1``
  with ``X_max = Y_max = 4 F cos45``. The drag ``(d_x U^2 cos^2 b, d_y U^2 sin^2 b)`` meets it at
  ``U*(b) = (d_x cos^2 b / X_max + d_y sin^2 b / Y_max)^(-1/2)``: an ellipse in the current's
  velocity plane with semi-axes ``sqrt(X_max/d_x)``, ``sqrt(Y_max/d_y)``.
"""

import math
import shutil
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from bluerov_cli import capability, config
from bluerov_cli.allocation import ThrusterLayout
from bluerov_cli.cli import app
from bluerov_cli.environment import CurrentModel
from bluerov_cli.metrics import final_window_s
from bluerov_cli.shipped import DEFAULT_CASE
from bluerov_cli.studies.capability import (
    CapabilityResult,
    CapabilityStudy,
    current_warning,
    warn_sweep_beyond_capability,
)
from bluerov_cli.studies.common import run_gains
from bluerov_cli.studies.load import load_results

VEHICLES = ROOT / "configs" / "vehicles"
DIRECTIONS = np.arange(0.0, 360.0, 7.5)


@pytest.fixture(scope="module")
def paper():
    return config.load_vehicle(VEHICLES / "bluerov2-paper.toml")


def clip_closed_form(vehicle, directions_deg):
    lin, quad = np.asarray(vehicle.linear_damping), np.asarray(vehicle.quadratic_damping)
    limit = np.asarray(vehicle.thrust_limits)
    axis = (-lin + np.sqrt(lin ** 2 + 4 * quad * limit)) / (2 * quad)  # per axis [m/s]
    b = np.radians(directions_deg)
    with np.errstate(divide="ignore"):
        return np.minimum(axis[0] / np.abs(np.cos(b)), axis[1] / np.abs(np.sin(b)))


def test_static_clip_matches_closed_form(paper):
    ours = capability.static_curve(paper, DIRECTIONS, "clip")
    np.testing.assert_allclose(ours, clip_closed_form(paper, DIRECTIONS), rtol=1e-8)
    # Head-on: 1/2 rho C_D A_x U^2 = 88.3 N, rho = 1025 kg/m^3, C_D = 0.5, A_x = 0.048 m^2.
    assert ours[0] == pytest.approx(math.sqrt(88.3 / (0.5 * 1025 * 0.5 * 0.048)), rel=1e-8)


def test_static_clip_with_linear_damping_matches_closed_form(paper):
    vehicle = replace(paper, linear_damping=(13.7, 4.0, 0.5))
    ours = capability.static_curve(vehicle, DIRECTIONS, "clip")
    np.testing.assert_allclose(ours, clip_closed_form(vehicle, DIRECTIONS), rtol=1e-8)


def test_static_thrusters_ellipse_for_symmetric_limits(paper):
    vectored = config.load_vehicle(VEHICLES / "bluerov2-vectored.toml")
    force = 50.0
    layout = ThrusterLayout(tuple(replace(t, forward_limit_n=force, reverse_limit_n=force)
                                  for t in vectored.thrusters.thrusters),
                            factors=vectored.thrusters.factors)
    vehicle = replace(paper, thrusters=layout)
    top = 4 * force * math.cos(math.pi / 4)
    b = np.radians(DIRECTIONS)
    dx, dy = paper.quadratic_damping[:2]
    expected = (dx * np.cos(b) ** 2 / top + dy * np.sin(b) ** 2 / top) ** -0.5
    np.testing.assert_allclose(capability.static_curve(vehicle, DIRECTIONS, "thrusters"),
                               expected, rtol=1e-7)


def test_static_needs_thrusters_for_the_thruster_model(paper):
    with pytest.raises(ValueError, match="no \\[thrusters\\] table"):
        capability.static_curve(paper, [0.0], "thrusters")


def test_dynamic_curve_rule():
    errors = np.array([[[0.1, 0.2], [0.5, 0.4], [2.0, 0.1], [0.3, 0.2]],   # third fails
                       [[np.inf, 0.1], [0.1, 0.1], [0.1, 0.1], [0.1, 0.1]]])  # diverged first
    speeds = [0.5, 1.0, 1.5, 2.0]
    np.testing.assert_array_equal(capability.dynamic_curve(errors, speeds, 1.0), [1.0, 0.0])
    np.testing.assert_array_equal(capability.dynamic_curve(errors, speeds, 5.0), [2.0, 0.0])


def test_dynamic_never_exceeds_static(paper):
    """Past the static capability ``U*`` the clip cannot hold the drag, and the vehicle drifts
    at least at the excess speed ``U - U*`` (where the relative speed comes back to ``U*``): its
    error in the station-keeping window, from ``t_w``, exceeds ``max_error`` once
    ``U - U* > max_error / (t_w - t_s)``, ``t_s`` the time the thrust saturates (taken as
    20 s, the start-up transient). The tolerance is that plus one step of the speed grid."""
    case = config.load_case(DEFAULT_CASE).with_overrides(duration_s=120.0, samples=2)
    directions, max_error = [0.0, 90.0], 5.0
    static = capability.static_curve(case.vehicle, directions, "clip")
    speeds = capability.speed_grid(1.25 * static.max(), 16)
    scenarios = capability.dynamic_scenarios(case.scenarios(run_gains(case))[0], directions,
                                             speeds, case.samples)
    errors = capability.station_errors(scenarios, batch_size=20).reshape(2, 16, 2)
    dynamic = capability.dynamic_curve(errors, speeds, max_error)
    window_start = case.duration_s - final_window_s(np.array([0.0, case.duration_s]))
    tolerance = max_error / (window_start - 20.0) + (speeds[1] - speeds[0])
    assert np.all(dynamic <= static + tolerance)
    assert np.all(dynamic > 0)
    # In sway the bound is reached near the static capability: the comparison is not empty.
    assert dynamic[1] > static[1] - 3 * (speeds[1] - speeds[0])
    # The chunks do not change the numbers.
    again = capability.station_errors(scenarios, batch_size=64).reshape(2, 16, 2)
    np.testing.assert_array_equal(errors, again)


def test_dynamic_scenarios_layout(paper):
    case = config.load_case(DEFAULT_CASE)
    base = case.scenarios()[0]
    scenarios = capability.dynamic_scenarios(base, [0.0, 90.0], [0.5, 1.0, 1.5], 2)
    assert len(scenarios) == 12
    sc = scenarios[2 * 3 * 1 + 2 * 2 + 1]  # direction 90, speed 1.5, sample 1
    assert sc.current.speed_mps == 1.5 and sc.stream == (1,) and sc.sample == 1
    assert sc.current.heading_deg == pytest.approx(90.0 + math.degrees(base.setpoint[2]))
    assert sc.current.cv == base.current.cv and sc.gains == base.gains


def test_warning_beyond_static_capability():
    case = config.load_case(DEFAULT_CASE)
    assert current_warning(case) is None
    heading = math.degrees(case.setpoint[2]) + 90.0
    fast = case.with_overrides(current=CurrentModel(2.0, heading, 0.1))
    line = current_warning(fast)
    assert line.startswith(f"warning: {case.name}: the mean current, 2 m/s toward 90 deg off")
    assert "(1.86 m/s)" in line
    assert current_warning(case.with_overrides(current=CurrentModel(1.8, heading))) is None


def test_capability_command(tmp_path):
    out = tmp_path / "cap"
    result = CliRunner().invoke(app, ["capability", str(VEHICLES / "bluerov2-vectored.toml"),
                                      "--direction-step", "90", "--speeds", "3", "--samples",
                                      "2", "--duration", "30", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "applies its thrusters' mixed force" in result.output
    for name in ("capability.csv", "dynamic.csv", "manifest.toml", "plots/capability.png"):
        assert (out / name).is_file(), name
    loaded = CapabilityResult.load(out)
    assert list(loaded.polar.columns) == ["direction_deg", "static_applied_mps", "static_clip_mps",
                                          "static_thrusters_mps", "dynamic_mps"]
    assert list(loaded.polar["direction_deg"]) == [0, 90, 180, 270]
    assert len(loaded.grid) == 4 * 3 * 2
    assert loaded.manifest["command"] == "capability"
    limits = loaded.manifest["capability"]["thruster_axis_limits"]
    assert limits["surge+"] == pytest.approx(2 * math.cos(math.pi / 4) * 9.80665 * (5.25 + 4.07),
                                             rel=1e-4)
    # Saved again, the same bytes.
    loaded.save(tmp_path / "again")
    for name in ("capability.csv", "dynamic.csv"):
        assert (tmp_path / "again" / name).read_bytes() == (out / name).read_bytes()
    # The studies' loader reads it back by its manifest's command.
    again = load_results(out)
    assert isinstance(again, CapabilityResult)
    pd.testing.assert_frame_equal(again.polar, loaded.polar)
    pd.testing.assert_frame_equal(again.grid, loaded.grid)


def test_capability_refuses_a_step_that_does_not_divide_a_turn():
    for step in (7.0, 0.0, -10.0):
        with pytest.raises(config.ConfigError, match="--direction-step: must divide 360"):
            CapabilityStudy.from_files(DEFAULT_CASE, direction_step_deg=step)


def test_run_and_tune_warn_of_a_current_beyond_capability(tmp_path):
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    case_file = tmp_path / "configs" / "cases" / "fast.toml"
    text = DEFAULT_CASE.read_text()
    assert "speed_mps = 1.0\n" in text
    # The base case with a 3 m/s current: beyond the clip's 2.6 m/s in its direction.
    case_file.write_text(text.replace("speed_mps = 1.0\n", "speed_mps = 3.0\n"))
    case = config.load_case(case_file)
    toward = case.current.heading_deg - math.degrees(case.setpoint[2])
    result = CliRunner().invoke(app, ["run", str(case_file), "--duration", "10", "--out",
                                      str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert f"warning: {case.name}: the mean current, 3 m/s toward {toward:g} deg" in result.output
    quiet = CliRunner().invoke(app, ["run", str(case_file), "--duration", "10", "--quiet",
                                     "--out", str(tmp_path / "quiet")])
    assert "warning" not in quiet.output
    tuned = CliRunner().invoke(app, ["tune", str(case_file), "--no-verify", "--out",
                                     str(tmp_path / "tune")])
    assert f"warning: {case.name}: the mean current, 3 m/s" in tuned.output


def test_sweep_warns_once_per_case():
    sweep = config.load_sweep(ROOT / "configs" / "sweeps" / "envelope.toml")
    lines = []
    warn_sweep_beyond_capability(sweep, lines.append)
    assert lines == []  # the envelope's currents stay within the capability
    heading = math.degrees(sweep.cases[0].setpoint[2]) + 90.0
    wide = replace(sweep, grid={"speed_mps": (0.5, 2.0, 2.5), "heading_deg": (heading,),
                                "cv": (0.0, 0.1)})
    warn_sweep_beyond_capability(wide, lines.append)
    assert len(lines) == 1
    assert lines[0].endswith("; and 1 more of the sweep's currents")  # cv moves no mean


@pytest.mark.parametrize("option", ["--max-error", "--duration"])
def test_a_bound_that_is_not_positive_is_refused_against_its_option(tmp_path, option):
    out = tmp_path / "cap"
    result = CliRunner().invoke(app, ["capability", str(ROOT / "configs" / "vehicles" /
                                                        "bluerov2-paper.toml"),
                                      option, "-1", "--no-dynamic", "--out", str(out)])
    assert result.exit_code == 2
    assert f"{option}: must be positive, got -1" in result.output
    assert not out.exists()


def test_a_fine_direction_step_is_refused_by_the_size_limits_before_any_work(tmp_path):
    """3,600 directions × 20 speeds × 16 samples of 120 s pass the limit of scenario-steps:
    refused in one line, against the options, before the directions are listed or the static
    curves drawn (the run itself checks too, for a study made in Python); more than 3,600
    directions are refused with or without the dynamic stage."""
    out = tmp_path / "cap"
    result = CliRunner().invoke(app, ["capability", str(ROOT / "configs" / "vehicles" /
                                                        "bluerov2-paper.toml"),
                                      "--direction-step", "0.1", "--samples", "16",
                                      "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert "error: --direction-step, --samples, --duration: needs 1,152,000 scenarios × 12,000 " \
        "steps" in result.output.replace("\n", "")
    assert "--no-limits" in result.output and not out.exists()
    study = CapabilityStudy.from_files(DEFAULT_CASE, direction_step_deg=90.0, samples=16)
    with pytest.raises(config.ConfigError, match="scenarios × 12,000 steps"):
        replace(study, directions_deg=tuple(np.arange(3600) * 0.1)).run()
    for dynamic in ((), ("--no-dynamic",)):  # a list of 3.6e9 directions, neither
        result = CliRunner().invoke(app, ["capability", str(DEFAULT_CASE), *dynamic,
                                          "--direction-step", "1e-7", "--out", str(out)])
        assert result.exit_code == 2, result.output
        assert "--direction-step: at most 3600 directions" in result.output


def test_station_errors_report_their_progress_within_a_chunk():
    """One chunk of four 20 s scenarios: the progress moves while it runs, not only at its end,
    and ends at every scenario."""
    case = config.load_case(DEFAULT_CASE).with_overrides(duration_s=20.0, samples=4)
    reports = []
    capability.station_errors(case.scenarios(), batch_size=1024,
                              progress=lambda done, total: reports.append((done, total)))
    assert reports[-1] == (4, 4)
    assert any(0 < done < 4 for done, _ in reports), reports
    assert [done for done, _ in reports] == sorted(done for done, _ in reports)
