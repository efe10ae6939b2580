"""File schemas: the shipped files against their JSON Schema, one-line errors, round trips."""

import copy
import tomllib
from dataclasses import replace
from pathlib import Path

import jsonschema
import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from bluerov_cli import config
from bluerov_cli.errors import ConfigError
from bluerov_cli.pid import GainSet, PIDGains

FOLDERS = {"case": "cases", "gains": "gains", "vehicle": "vehicles", "objective": "objectives",
           "sweep": "sweeps"}
SHIPPED = [(kind, path) for kind, folder in FOLDERS.items()
           for path in sorted((ROOT / "configs" / folder).glob("*.toml"))]


def toml(path: Path) -> dict:
    return tomllib.loads(path.read_text())


def schema_errors(kind: str, document: dict) -> list:
    validator = jsonschema.Draft202012Validator(config.json_schema(kind))
    return list(validator.iter_errors(document))


def test_every_kind_has_a_valid_json_schema():
    assert config.SCHEMA_KINDS == tuple(FOLDERS)
    assert {kind for kind, _ in SHIPPED} == set(FOLDERS)  # and shipped files of every kind
    for kind in config.SCHEMA_KINDS:
        schema = config.json_schema(kind)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert schema["additionalProperties"] is False


def test_an_unknown_kind_is_refused():
    with pytest.raises(ConfigError, match="kind: must be one of case, gains, vehicle, "
                                          "objective, sweep, got 'boat'"):
        config.json_schema("boat")


@pytest.mark.parametrize(("kind", "path"), SHIPPED, ids=[p.name for _, p in SHIPPED])
def test_every_shipped_file_validates_against_its_schema(kind, path):
    assert schema_errors(kind, toml(path)) == []
    assert config.detect_kind(path) == kind


BASE = ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"
VEHICLE = ROOT / "configs" / "vehicles" / "bluerov2-paper.toml"
OBJECTIVE = ROOT / "configs" / "objectives" / "balanced.toml"
ENVELOPE = ROOT / "configs" / "sweeps" / "envelope.toml"
PAPER_GAINS = ROOT / "configs" / "gains" / "paper-balanced.toml"


def _set(document: dict, dotted: str, value) -> dict:
    """A deep copy of ``document`` with ``dotted`` set to ``value`` (removed for ``...``)."""
    document = copy.deepcopy(document)
    *tables, key = dotted.split(".")
    target = document
    for table in tables:
        target = target.setdefault(table, {})
    if value is ...:
        del target[key]
    else:
        target[key] = value
    return document


BAD_DOCUMENTS = [
    # (kind, file, dotted key, new value (... removes it), the one line the loader prints)
    ("case", BASE, "current.cv", -0.1, "current.cv: must be at least 0, got -0.1"),
    ("case", BASE, "current.speeed", 2.0, "current.speeed: unknown key"),
    ("case", BASE, "current.speed_mps", "fast", "current.speed_mps: must be a number, got str "
                                                "'fast'"),
    ("case", BASE, "current.speed_mps", True, "current.speed_mps: must be a number, got bool "
                                              "True"),
    ("case", BASE, "current.speed_mps", ..., "current.speed_mps: missing value"),
    ("case", BASE, "current.speed_mps", 21.0, "current.speed_mps: must be at most 20, got 21"),
    ("case", BASE, "noise.level", "lv9", "noise.level: must be 'off', 'lv1' or 'lv2', got "
                                         "'lv9'"),
    ("case", BASE, "noise.sigma", [0.1, 0.1, 0.1], "noise.sigma: give either level or sigma, "
                                                   "not both"),
    ("case", BASE, "simulation.seed", 1.5, "simulation.seed: must be an integer, got float 1.5"),
    ("case", BASE, "simulation.samples", 0, "simulation.samples: must be at least 1, got 0"),
    ("case", BASE, "simulation.dt_s", 0.0, "simulation.dt_s: must be positive, got 0"),
    ("case", BASE, "control", "fixed", "control: must be a table, got str"),
    ("vehicle", VEHICLE, "damping.linear", [0.0, -1.0, 0.0],
     "damping.linear: values must be at least 0, got -1"),
    ("vehicle", VEHICLE, "damping.areas_m2", [0.048, 0.1],
     "damping.areas_m2: must be a list of 3 values, got [0.048, 0.1]"),
    ("vehicle", VEHICLE, "mass_kg", 0, "mass_kg: must be positive, got 0"),
    ("gains", PAPER_GAINS, "yaw.n", -1.0, "yaw.n: must be positive, got -1"),
    ("objective", OBJECTIVE, "select", "best", "select: must be 'max-integral-gain', "
                                               "'min-rise-time' or 'min-settling-time', got "
                                               "'best'"),
    ("objective", OBJECTIVE, "design.alphas", [], "design.alphas: must be a non-empty list"),
    ("objective", OBJECTIVE, "bounds", ..., "bounds: missing value"),
    ("sweep", ENVELOPE, "grid.cv", [0.0, -0.1], "grid.cv: values must be at least 0, got -0.1"),
    ("sweep", ENVELOPE, "grid.current_speed", [1.0], "grid.current_speed: unknown case key; a "
     "grid varies speed_mps, heading_deg, cv, correlation_time_s, noise, gains"),
    ("sweep", ENVELOPE, "grid", {}, "grid: empty grid: give at least one key, or leave [grid] "
                                    "out"),
    ("sweep", ENVELOPE, "timeseries", "some", "timeseries: must be 'none', 'first-sample' or "
                                              "'all', got 'some'"),
]


@pytest.mark.parametrize(("kind", "source", "key", "value", "line"), BAD_DOCUMENTS,
                         ids=[f"{b[0]}-{b[2]}" for b in BAD_DOCUMENTS])
def test_a_bad_document_fails_the_schema_and_the_loader_names_file_and_key(
        tmp_path, kind, source, key, value, line):
    document = _set(toml(source), key, value)
    assert schema_errors(kind, document), "the JSON Schema accepts the bad document"
    path = tmp_path / source.name  # the files it names are not beside it: the schema fails first
    path.write_text(config.dump_toml(document))
    with pytest.raises(ConfigError) as error:
        config.LOADERS[kind](path)
    assert str(error.value) == f"{path}: {line}"


def test_an_array_of_tables_is_counted_and_its_table_at_fault_named(tmp_path):
    """Thrusters are an array of tables: too few is a count, not a dump of the tables, and a
    bad value says which table (1-based, as they stand in the file)."""
    heavy = toml(ROOT / "configs" / "vehicles" / "bluerov2-heavy.toml")
    path = tmp_path / "vehicle.toml"
    few = {**heavy, "thrusters": {"thruster": heavy["thrusters"]["thruster"][:2]}}
    second = [dict(unit) for unit in heavy["thrusters"]["thruster"]]
    second[1]["forward_limit_n"] = -1.0
    for document, line in (
            (few, "thrusters.thruster: must have at least 3 tables, got 2"),
            ({**heavy, "thrusters": {"thruster": second}},
             "thrusters.thruster.forward_limit_n: must be positive, got -1 "
             "([[thrusters.thruster]] number 2)")):
        assert schema_errors("vehicle", document)
        path.write_text(config.dump_toml(document))
        with pytest.raises(ConfigError) as error:
            config.load_vehicle(path)
        assert str(error.value) == f"{path}: {line}"


def test_a_huge_integer_is_too_large_not_a_traceback(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(BASE.read_text().replace("duration_s = 600.0", "duration_s = 1" + "0" * 400))
    with pytest.raises(ConfigError, match=r"simulation\.duration_s: is too large$"):
        config.load_case(path)


def test_the_loader_checks_what_the_schema_cannot(tmp_path):
    """Paths are resolved against the file; rules across keys name the key at fault."""
    case = tmp_path / "case.toml"
    text = BASE.read_text().replace('"../', f'"{ROOT}/configs/')
    case.write_text(text.replace("paper-balanced.toml", "nowhere.toml"))
    with pytest.raises(ConfigError, match=r"case\.toml: control\.gains: file not found: .*/"
                                          r"nowhere\.toml$"):
        config.load_case(case)
    case.write_text(text.replace('mode = "fixed"', 'mode = "tuned"'))
    with pytest.raises(ConfigError, match=r"control\.base_case: a tuned case needs the base case"):
        config.load_case(case)
    case.write_text(text.replace("record_interval_s = 0.1", "record_interval_s = 0.015"))
    with pytest.raises(ConfigError, match=r"simulation\.record_interval_s: must be a whole "
                                          r"number of steps of 0\.01 s, got 0\.015 s$"):
        config.load_case(case)


def test_overrides_are_checked_by_the_same_rules(base_case):
    with pytest.raises(ConfigError, match=r"simulation\.duration_s: must cover at least two "
                                          r"record intervals \(0\.2 s\), got 0\.1 s$"):
        base_case.with_overrides(duration_s=0.1)
    with pytest.raises(ConfigError, match=r"simulation\.duration_s: must be positive, got -5$"):
        base_case.with_overrides(duration_s=-5.0)
    with pytest.raises(ConfigError, match=r"simulation\.samples: must be at most 1000000"):
        base_case.with_overrides(samples=10**7)
    assert base_case.with_overrides(duration_s=20.0).duration_s == 20.0


def test_quadratic_damping_from_the_drag_parameters():
    """1/2 rho C_D A_i (eq. 3-5 of the paper) with C_D = 0.5 (Section 3.1), A = 0.048, 0.10 and
    0.07 (Table 2) and rho = 1025 kg/m^3: 12.3, 25.625 and 17.9375."""
    vehicle = config.load_vehicle(VEHICLE)
    assert vehicle.quadratic_damping == pytest.approx((12.3, 25.625, 17.9375), rel=1e-15)
    assert vehicle.thrust_limits == (88.3, 88.3, 17.5)


def test_the_grid_keeps_the_order_of_the_file(tmp_path):
    """The order of the grid's keys orders the cartesian product of the sweep."""
    text = ENVELOPE.read_text().replace('"../cases/', f'"{ROOT}/configs/cases/') \
        .replace('"../gains/', f'"{ROOT}/configs/gains/')
    grid = text.index("[grid]")
    path = tmp_path / "sweep.toml"
    path.write_text(text[:grid] + '[grid]\ncv = [0.0, 0.2]\nnoise = ["lv2"]\nspeed_mps = [0.5]\n')
    sweep = config.load_sweep(path)
    assert list(sweep.grid) == ["cv", "noise", "speed_mps"]
    assert sweep.grid == {"cv": (0.0, 0.2), "noise": ("lv2",), "speed_mps": (0.5,)}


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "cases").glob("*.toml")),
                         ids=lambda p: p.name)
def test_a_case_written_out_loads_back_the_same(tmp_path, path):
    """The manifest's copy of a case (``Case.to_dict``) is a case file of the same case."""
    case = config.load_case(path)
    document = case.to_dict()
    assert schema_errors("case", tomllib.loads(config.dump_toml(document))) == []
    copy = tmp_path / path.name
    copy.write_text(config.dump_toml(document))
    again = config.load_case(copy)
    assert replace(again, path=case.path) == case


finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e12, max_value=1e12)
positive = st.floats(min_value=1e-6, max_value=1e6)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(finite, finite, finite, positive), min_size=3, max_size=3))
def test_gains_round_trip(tmp_path_factory, values):
    """load(write(gains)) == gains, to the bit."""
    gains = GainSet(*(PIDGains(*v) for v in values), name="round-trip",
                    provenance={"source": "test"})
    path = tmp_path_factory.mktemp("gains") / "gains.toml"
    path.write_text(config.dump_toml(config.gains_to_dict(gains)))
    again = config.load_gains(path)
    assert again == gains
    assert again.provenance == gains.provenance
    assert [g.as_tuple() for g in again.axes] == [tuple(v) for v in values]


def test_deep_nesting_is_one_line_not_a_recursion_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match=r"deep\.toml: arrays or tables nested too deeply$"):
        config.load_any(path)
