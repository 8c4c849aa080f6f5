"""A short soak (``./crane soak``, crane_bringup.soak) as a graph test.

Twelve moves there and back in one lockstep graph, the controller switched before each:
every move must arrive and nothing may grow from move 10 to move 12.
"""

from pathlib import Path

import pytest

from crane_bringup import soak
from crane_bringup.run_parameters import NODES

CONFIG = Path(__file__).resolve().parents[1] / 'config'
MOVES = 12


def test_moves_back_to_back_arrive_and_nothing_grows(tmp_path):
    moves = []
    result = soak.run(soak.soak_graph(CONFIG, tmp_path), MOVES, moves.append)
    lines = [soak.format_move(move, MOVES) for move in moves]
    assert result.outcome.passed, '\n'.join([*lines, soak.format_report(result)])
    assert len(moves) == MOVES
    # every controller went both ways, each move from where the last one ended
    assert {(move.controller, move.target_m) for move in moves} == {
        (controller, target) for controller in soak.CONTROLLERS for target in soak.TARGETS}
    for previous, move in zip(moves, moves[1:]):
        assert move.start_m == pytest.approx(previous.end_position_m, abs=1e-3)
        assert abs(move.start_m - move.target_m) == pytest.approx(0.2, abs=2e-3)
    assert set(result.resources) == {*NODES, soak.THIS_PROCESS}
