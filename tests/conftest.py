import sys
from dataclasses import replace
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

BASE_CASE = ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"
REFERENCE = ROOT / "configs" / "reference"
"""The paper's values and Figure 13 as data (copied from the study's reference tables)."""


@pytest.fixture(scope="session")
def base_case():
    from bluerov_cli.config import load_case

    return load_case(BASE_CASE)


@pytest.fixture(scope="session")
def still_base_scenario(base_case):
    """The base case with the paper's balanced gains, noise off and a constant current."""
    from bluerov_cli.environment import CurrentModel

    sc = base_case.scenarios()[0]
    return replace(sc, current=CurrentModel(1.0, 30.0, 0.0), noise_sigma=(0.0, 0.0, 0.0))

