"""Property tests (hypothesis): heading wrapping, and the file round trip of cases, gains and
vehicles (load → write its dict form with ``config.dump_toml`` → load gives the same object)."""

import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from bluerov_cli import AXES
from bluerov_cli.config import (
    CONTROL_MODES,
    LINEARISATIONS,
    MAX_CV,
    MAX_SPEED_MPS,
    dump_toml,
    gains_to_dict,
    load_case,
    load_gains,
    load_vehicle,
)
from bluerov_cli.dynamics import wrap_angle
from bluerov_cli.environment import NOISE_LEVELS
from bluerov_cli.pid import ANTI_WINDUP, PIDGains

EPS = np.finfo(float).eps

# --- wrap_angle --------------------------------------------------------------------------------

angles = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False)


def at_the_boundaries(test):
    """The angles at and next to the ends of the interval, and zero, besides those drawn."""
    for angle in (math.pi, -math.pi, 3 * math.pi, -3 * math.pi, np.nextafter(math.pi, 4.0),
                  np.nextafter(-math.pi, -4.0), 0.0, -0.0):
        test = example(float(angle))(test)
    return test


def rounding(angle: float) -> float:
    """What ``angle + 2 pi k`` may lose to rounding [rad]: a few ulp of the larger term."""
    return 4 * EPS * (abs(angle) + math.pi)


def wrap(angle: float) -> float:
    return float(wrap_angle(np.array([angle]))[0])


@at_the_boundaries
@given(angles)
def test_wrapped_angle_is_in_the_half_open_interval(angle):
    assert -math.pi < wrap(angle) <= math.pi


@at_the_boundaries
@given(angles)
def test_wrapping_adds_a_whole_number_of_turns(angle):
    turns = (wrap(angle) - angle) / (2 * math.pi)
    assert abs(wrap(angle) - angle - 2 * math.pi * round(turns)) <= rounding(angle)


@at_the_boundaries
@given(angles)
def test_wrapping_is_idempotent(angle):
    assert wrap(wrap(angle)) == wrap(angle)


@at_the_boundaries
@given(angles)
def test_wrapping_is_odd_except_at_the_boundary(angle):
    """wrap(-a) = -wrap(a), but where wrap(a) is (to rounding) +-pi: wrap(-a) is +-pi too there,
    with either sign (wrap(pi) = wrap(-pi) = pi, the interval being open at -pi)."""
    if math.pi - abs(wrap(angle)) <= rounding(angle):
        assert math.pi - abs(wrap(-angle)) <= rounding(angle)
    else:
        assert abs(wrap(-angle) + wrap(angle)) <= rounding(angle)


# --- config round trips --------------------------------------------------------------------------

positive = st.floats(min_value=1e-6, max_value=1e6)
not_negative = st.floats(min_value=0.0, max_value=1e6)
finite = st.floats(min_value=-1e6, max_value=1e6)
texts = st.text(st.characters(blacklist_categories=("Cs",)), max_size=20)
names = st.text(st.characters(whitelist_categories=("L", "N"), whitelist_characters="-_."),
                min_size=1, max_size=20).filter(lambda name: name.strip(".") != "")


def round_trip(path: Path, load, to_document):
    """Load ``path``, write the dict form of what it gives back over it, load it again."""
    first = load(path)
    path.write_text(dump_toml(to_document(first)), encoding="utf-8")
    return first, load(path)


def vehicle_document(vehicle) -> dict:
    """A vehicle in the file format of configs/vehicles/, with its quadratic damping given."""
    return {"name": vehicle.name, "mass_kg": vehicle.mass_kg,
            "yaw_inertia_kg_m2": vehicle.yaw_inertia_kg_m2,
            "added_mass": dict(zip(("surge_kg", "sway_kg", "yaw_kg_m2"), vehicle.added_mass)),
            "damping": {"linear": list(vehicle.linear_damping),
                        "quadratic": list(vehicle.quadratic_damping)},
            "propulsion": {"lowpass_cutoff_hz": vehicle.lowpass_cutoff_hz,
                           "force_limit_n": vehicle.thrust_limits[0],
                           "moment_limit_nm": vehicle.thrust_limits[2]}}


@st.composite
def vehicle_files(draw):
    """Vehicle documents over the valid ranges, damping as drag parameters or quadratic."""
    if draw(st.booleans()):
        damping = {"quadratic": draw(st.lists(not_negative, min_size=3, max_size=3))}
    else:
        damping = {"drag_coefficient": draw(not_negative),
                   "areas_m2": draw(st.lists(not_negative, min_size=3, max_size=3))}
        if draw(st.booleans()):
            damping["water_density_kg_m3"] = draw(positive)
    if draw(st.booleans()):
        damping["linear"] = draw(st.lists(not_negative, min_size=3, max_size=3))
    return {"name": draw(texts), "description": draw(texts), "mass_kg": draw(positive),
            "yaw_inertia_kg_m2": draw(positive),
            "added_mass": {"surge_kg": draw(not_negative), "sway_kg": draw(not_negative),
                           "yaw_kg_m2": draw(not_negative)},
            "damping": damping,
            "propulsion": {"lowpass_cutoff_hz": draw(positive), "force_limit_n": draw(positive),
                           "moment_limit_nm": draw(positive)}}


@st.composite
def gains_files(draw):
    """Gains documents: any finite kp, ki, kd, a positive n, optional design targets and
    provenance."""
    document = {"name": draw(names)}  # a gains set names figures and folders
    for axis in AXES:
        table = {"kp": draw(finite), "ki": draw(finite), "kd": draw(finite), "n": draw(positive)}
        for target in ("bandwidth_rad_s", "phase_margin_deg"):
            if draw(st.booleans()):
                table[target] = draw(positive)
        document[axis] = table
    provenance = draw(st.dictionaries(st.sampled_from(["source", "objective", "case", "n"]),
                                      st.one_of(texts, finite, st.integers(-10**6, 10**6))))
    if provenance:
        document["provenance"] = provenance
    return document


def gains_document(gains) -> dict:
    return gains_to_dict(gains, targets=gains.provenance.get("targets"))


TIMELESS_READINGS = tuple(r for r in LINEARISATIONS if r != "snapshot")
"""The plant readings that need no time of the run."""


@st.composite
def case_files(draw):
    """Case documents over the valid ranges of README "Case files" (the vehicle and gains files
    beside them)."""
    dt = draw(st.floats(min_value=1e-4, max_value=1.0))
    record = dt * draw(st.integers(1, 100))
    headings = st.floats(min_value=-360.0, max_value=360.0)
    control = {"mode": draw(st.sampled_from(CONTROL_MODES)), "gains": "gains.toml",
               "anti_windup": draw(st.sampled_from(ANTI_WINDUP)),
               # A snapshot reading must fall on a step within the run: tests/test_linearize.py
               "linearisation": draw(st.sampled_from(TIMELESS_READINGS))}
    if control["mode"] == "tuned":
        control["base_case"] = "base.toml"
    if draw(st.booleans()):
        noise = {"level": draw(st.sampled_from(sorted(NOISE_LEVELS)))}
    else:
        noise = {"sigma": draw(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3))}
    return {
        "name": draw(names), "description": draw(texts), "vehicle": "vehicle.toml",
        "current": {"speed_mps": draw(st.floats(0.0, MAX_SPEED_MPS)), "heading_deg": draw(headings),
                    "cv": draw(st.floats(0.0, MAX_CV)),
                    "correlation_time_s": draw(positive)},
        "noise": noise,
        "control": control,
        "setpoint": {"x_m": draw(finite), "y_m": draw(finite), "heading_deg": draw(headings)},
        "initial": {"x_m": draw(finite), "y_m": draw(finite), "heading_deg": draw(headings),
                    "u_mps": draw(st.floats(-MAX_SPEED_MPS, MAX_SPEED_MPS)),
                    "v_mps": draw(st.floats(-MAX_SPEED_MPS, MAX_SPEED_MPS)),
                    "r_deg_s": draw(st.floats(-3600.0, 3600.0))},
        "simulation": {"duration_s": record * draw(st.floats(2.0, 1e4)), "dt_s": dt,
                       "record_interval_s": record, "seed": draw(st.integers(0, 2**63 - 1)),
                       "samples": draw(st.integers(1, 1_000_000))},
    }


@given(vehicle_files())
def test_vehicle_file_round_trip(document):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "vehicle.toml"
        path.write_text(dump_toml(document), encoding="utf-8")
        first, second = round_trip(path, load_vehicle, vehicle_document)
    assert second == first
    damping, propulsion = document["damping"], document["propulsion"]
    if "quadratic" in damping:
        quadratic = tuple(damping["quadratic"])
    else:  # 1/2 rho C_D A_i, eq. (3)-(5) of the paper, rho 1025 kg/m^3 unless given
        rho = damping.get("water_density_kg_m3", 1025.0)
        quadratic = tuple(0.5 * rho * damping["drag_coefficient"] * a for a in damping["areas_m2"])
    assert (first.name, first.mass_kg, first.yaw_inertia_kg_m2, first.added_mass,
            first.linear_damping, first.quadratic_damping, first.lowpass_cutoff_hz,
            first.thrust_limits) == (
        document["name"], document["mass_kg"], document["yaw_inertia_kg_m2"],
        tuple(document["added_mass"].values()), tuple(damping.get("linear", (0.0,) * 3)),
        quadratic, propulsion["lowpass_cutoff_hz"],
        (propulsion["force_limit_n"], propulsion["force_limit_n"], propulsion["moment_limit_nm"]))


@given(gains_files())
def test_gains_file_round_trip(document):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "gains.toml"
        path.write_text(dump_toml(document), encoding="utf-8")
        first, second = round_trip(path, load_gains, gains_document)
    assert second == first
    assert second.provenance == first.provenance  # not part of GainSet's equality
    assert first.name == document["name"]
    assert first.axes == tuple(PIDGains(*(document[axis][k] for k in ("kp", "ki", "kd", "n")))
                               for axis in AXES)
    targets = {axis: {k: v for k, v in document[axis].items()
                      if k in ("bandwidth_rad_s", "phase_margin_deg")} for axis in AXES}
    expected = document.get("provenance", {}) | ({"targets": targets}
                                                 if any(targets.values()) else {})
    assert first.provenance == expected


@given(case_files(), vehicle_files(), gains_files())
def test_case_file_round_trip(document, vehicle, gains):
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        (folder / "vehicle.toml").write_text(dump_toml(vehicle), encoding="utf-8")
        (folder / "gains.toml").write_text(dump_toml(gains), encoding="utf-8")
        (folder / "base.toml").write_text("", encoding="utf-8")  # a tuned case's base case
        path = folder / "case.toml"
        path.write_text(dump_toml(document), encoding="utf-8")
        first, second = round_trip(path, load_case, lambda case: case.to_dict())
    assert second == first
    current, noise, control, simulation = (document[k] for k in ("current", "noise", "control",
                                                                  "simulation"))
    sp, x0 = document["setpoint"], document["initial"]
    assert (first.name, first.description, first.current.speed_mps, first.current.heading_deg,
            first.current.cv, first.current.correlation_time_s) == (
        document["name"], document["description"], *current.values())
    assert first.noise_sigma == tuple(noise["sigma"] if "sigma" in noise
                                      else NOISE_LEVELS[noise["level"]])
    assert (first.control_mode, first.anti_windup, first.linearisation) == (
        control["mode"], control["anti_windup"], control["linearisation"])
    assert first.setpoint == (sp["x_m"], sp["y_m"], math.radians(sp["heading_deg"]))
    assert first.initial_state == (x0["x_m"], x0["y_m"], math.radians(x0["heading_deg"]),
                                   x0["u_mps"], x0["v_mps"], math.radians(x0["r_deg_s"]))
    assert (first.duration_s, first.dt_s, first.record_interval_s, first.seed,
            first.samples) == tuple(simulation.values())
