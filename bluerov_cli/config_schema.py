"""TOML reading and writing, and the value types of the configuration files' schemas.

The building blocks of :mod:`bluerov_cli.config`: every number is strict (no booleans, no
numeric strings) and finite, and every table refuses unknown keys.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal

import tomli_w
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    WrapValidator,
)

from bluerov_cli.environment import NOISE_LEVELS
from bluerov_cli.errors import ConfigError
from bluerov_cli.linearize import LINEARISATION_PATTERN, parse_linearisation

MAX_SPEED_MPS = 20.0
"""Current speeds above this [m/s] are typos, not oceans."""
MAX_CV = 10.0
MAX_SAMPLES = 1_000_000
MAX_DURATION_S = 1e7
MAX_POSITION_M = 1e6
"""Positions beyond this [m] are typos."""
MAX_SEED = 2**63 - 1


# ----------------------------------------------------------------------------------------------
# TOML


def read_toml(path) -> dict:
    """Parse a TOML file, turning every failure into a one-line :class:`ConfigError`."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ConfigError(path, None, "file not found") from None
    except IsADirectoryError:
        raise ConfigError(path, None, "is a directory, not a file") from None
    except tomllib.TOMLDecodeError as exc:
        if path.read_bytes().startswith(b"\xef\xbb\xbf"):
            raise ConfigError(path, None, "starts with a UTF-8 byte-order mark (BOM), which "
                              "TOML does not allow; save it as UTF-8 without BOM") from None
        raise ConfigError(path, None, f"TOML syntax error: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(path, None, "not a UTF-8 text file") from None
    except RecursionError:
        raise ConfigError(path, None, "arrays or tables nested too deeply") from None


def dump_toml(document: dict) -> str:
    """Serialise a TOML document (``None`` values dropped, paths as strings)."""
    return tomli_w.dumps(_clean(document))


def _clean(value):
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


# ----------------------------------------------------------------------------------------------
# Value types of the schemas. Numbers are strict (no booleans, no numeric strings) and finite;
# TOML integers are accepted where a real number is expected.


def real_number(**limits):
    """A finite real number [float] within ``limits`` (pydantic's ge, gt, le)."""
    return Annotated[float, Field(strict=True, allow_inf_nan=False, **limits)]


def triple(item):
    """A list of three values (one per axis; or low, high and points of a grid)."""
    return Annotated[list[item], Field(min_length=3, max_length=3)]


def non_empty(item):
    """A list of at least one value."""
    return Annotated[list[item], Field(min_length=1)]


class KeyedValueError(ValueError):
    """A check of a whole table that blames one of its keys (``key``, dotted within the table)."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


def one_message(message: str) -> WrapValidator:
    """Replace the errors of a union (one per alternative) by ``message``."""

    def validate(value, handler):
        try:
            return handler(value)
        except ValidationError:
            raise ValueError(f"{message}, got {value!r}") from None

    return WrapValidator(validate)


MAX_NAME_LENGTH = 100
"""Most characters of a run name: the results folder's and the figures' names add the options
and other names to it, and a file system's names end at 255 bytes (a character of UTF-8 takes
up to four)."""


def plain_name(value: str) -> str:
    """A run name becomes a folder under results/ and a figure's title: no separators or
    control characters, not only dots, no padding, at most :data:`MAX_NAME_LENGTH` characters."""
    if not value or value.strip(".") == "" or any(ch in value for ch in "/\\") \
            or not value.isprintable() or value != value.strip():
        raise ValueError(f"must be a plain folder name, got {value!r}")
    if len(value) > MAX_NAME_LENGTH:
        raise ValueError(f"must be at most {MAX_NAME_LENGTH} characters, got {len(value)}")
    return value


def whole_count(values: list) -> list:
    """A grid ``[low, high, points]``: the point count must be a whole number."""
    if values[2] != int(values[2]):
        raise ValueError(f"the number of points (third value) must be a whole number, got "
                         f"{values[2]:g}")
    if values[2] > MAX_GRID_POINTS:  # each point is a design: bounded before any work
        raise ValueError(f"at most {MAX_GRID_POINTS:,} points (third value), got "
                         f"{values[2]:g}")
    return values


MAX_GRID_POINTS = 10_000
"""Most points of one ``[low, high, points]`` grid."""


Real = real_number()
NonNegative = real_number(ge=0)
Positive = real_number(gt=0)
Text = Annotated[str, Field(strict=True)]
PathText = Annotated[str, Field(strict=True, description="Path relative to this file.")]
PlainName = Annotated[str, Field(strict=True), AfterValidator(plain_name)]
def _linearisation(value: str) -> str:
    """A plant reading: checked by :func:`~bluerov_cli.linearize.parse_linearisation`."""
    parse_linearisation(value)
    return value


Linearisation = Annotated[
    str, Field(strict=True, pattern=LINEARISATION_PATTERN,
               description="operating-point, still-water or snapshot[:T] (T in s, default 450)"),
    AfterValidator(_linearisation)]
Speed = real_number(ge=0, le=MAX_SPEED_MPS)
Heading = real_number(ge=-360.0, le=360.0)
CoefficientOfVariation = real_number(ge=0, le=MAX_CV)
Position = real_number(ge=-MAX_POSITION_M, le=MAX_POSITION_M)
BodySpeed = real_number(ge=-MAX_SPEED_MPS, le=MAX_SPEED_MPS)
TurnRate = real_number(ge=-3600.0, le=3600.0)
Duration = real_number(gt=0, le=MAX_DURATION_S)
Seed = Annotated[int, Field(strict=True, ge=0, le=MAX_SEED)]
Samples = Annotated[int, Field(strict=True, ge=1, le=MAX_SAMPLES)]
NoiseLevel = Literal[tuple(NOISE_LEVELS)]
NonNegativeTriple = triple(NonNegative)
GridRange = Annotated[NonNegativeTriple, AfterValidator(whole_count)]
SensitivityBound = real_number(ge=1.0)
SetpointWeight = real_number(ge=0, le=1)
Alpha = Annotated[Literal["max-integral-gain"] | Positive,
                  one_message('entries are "max-integral-gain" or positive numbers')]
Alphas = non_empty(Alpha)
CasePatterns = Annotated[
    non_empty(Text),
    BeforeValidator(lambda value: [value] if isinstance(value, str) else value,
                    json_schema_input_type=str | list[str]),
    one_message("must be a non-empty list of case files or glob patterns")]
Speeds = non_empty(Speed)
Headings = non_empty(Heading)
CoefficientsOfVariation = non_empty(CoefficientOfVariation)
PositiveValues = non_empty(Positive)
NoiseLevels = non_empty(NoiseLevel)
PathTexts = non_empty(PathText)


class FileTable(BaseModel):
    """A TOML table: unknown keys are refused (they are typos more often than not)."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


