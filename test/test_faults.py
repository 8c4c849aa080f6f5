"""The fault matrix (``./crane faults``, crane_bringup.faults) as graph tests.

Each row starts the real node processes (or ``./crane run`` itself) on a free ROS domain,
breaks something in the middle of a move, and checks the crane's ground truth and what the
user is told. Rows reproduce the defects of the fault issue; each failed before its fix.
"""

from pathlib import Path

import pytest

from crane_bringup.faults import Bench, FAULTS, format_outcome

CONFIG = Path(__file__).resolve().parents[1] / 'config'


@pytest.mark.parametrize('fault', FAULTS, ids=[fault.name for fault in FAULTS])
def test_the_fault_is_survived(fault, tmp_path):
    outcome = fault.run(Bench(CONFIG, tmp_path))
    assert outcome.passed, format_outcome(fault, outcome)
