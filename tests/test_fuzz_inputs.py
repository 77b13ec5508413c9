"""A bounded fuzz (hypothesis) of car YAML, candump, ASC and MCAP session files: no traceback (only a
one-line RigError) and no silent wrong success; the properties and input strategies are those of
scripts/fuzz_inputs.py, which runs the same targets for longer (``--seconds N``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

EXAMPLES = {"car_yaml": 60, "candump": 150, "asc": 150, "mcap": 25}
"""A few seconds each on this machine."""


@pytest.fixture(scope="module")
def table(load_script, tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    fuzz = load_script("fuzz_inputs")
    return fuzz.targets(tmp_path_factory.mktemp("fuzz"))


def test_a_damaged_inner_length_is_reported_not_allocated(load_script, table: dict) -> None:
    """Found by the fuzz: a flipped bit in a record's inner length made the reader allocate what it
    claimed (MemoryError)."""
    fuzz = load_script("fuzz_inputs")
    _strategy, check = table["mcap"]
    assert check([fuzz.ByteEdit("flip", 316, 7), fuzz.ByteEdit("cut", 2429, 1)]) in ("refused", "truncated")


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_no_traceback_and_no_silent_wrong_success(name: str, table: dict) -> None:
    strategy, check = table[name]
    outcomes: list[str] = []

    @settings(max_examples=EXAMPLES[name], deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def one(value: object) -> None:
        outcomes.append(check(value))

    one()
    assert len(outcomes) >= EXAMPLES[name] // 2
    if name == "mcap":  # the bit flips are seen: some files read as damaged or cut short, not all refused
        assert {"damaged", "truncated"} & set(outcomes)
    if name == "car_yaml":
        assert "refused" in outcomes
