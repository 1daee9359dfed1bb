"""Long validations, not in the default run: ``python -m pytest -m slow``."""

import pytest

from pyspam import extremes
from pyspam.validate import validate

pytestmark = pytest.mark.slow


def test_validate_side_32(tmp_path):
    """The cross-validation on a 1024-particle state (the default suite runs side 16)."""
    checks, _ = validate(32, tmp_path / "v", progress=lambda m: None)
    assert not [c.name for c in checks if c.passed is False]


@pytest.mark.parametrize("case", extremes.CASES, ids=lambda c: c.__name__)
def test_extreme_case_full_size(case, tmp_path):
    """Every stiff and extreme case at the size ``pyspam bench stability`` runs it."""
    from test_extremes import CHECKS  # the bounds, pinned in the tests

    CHECKS[case.__name__](case(tmp_path, quick=False))
