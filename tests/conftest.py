"""Shared test fixtures. Tests may read ../shared/data in place (it sits beside the checkout in CI);
the product itself never does."""
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    assert SHARED_DATA.is_dir(), f"{SHARED_DATA} is missing: tests read ../shared/data beside the checkout"
    return SHARED_DATA
