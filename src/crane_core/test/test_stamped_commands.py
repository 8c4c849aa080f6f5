import numpy as np
import pytest

from crane_core.config import PlantParams
from crane_core.linear_model import discretize
from crane_core.prediction import CommandedAccelerations
from crane_core.stamped_commands import CommandLateness, StampedCommands

PLANT = PlantParams(M=7.0, m=1.025, l=0.75, g=9.8)


def test_the_drive_applies_each_command_at_its_instant_and_a_new_plan_replaces_the_rest():
    queue = StampedCommands()
    queue.add(200, 0.1)
    queue.add(400, 0.2)
    assert queue.due(199) is None and not queue.waiting_at(100) and queue.waiting_at(200)
    assert queue.due(200) == 0.1
    queue.add(400, 0.2)                       # a repeat: nothing changes
    queue.add(600, 0.3)
    queue.add(400, 0.25)                      # a new plan from 400 drops what was after it
    assert queue.due(10_000) == 0.25 and queue.due(10_000) is None


def test_a_late_command_is_due_at_once_and_the_latest_of_several_wins():
    queue = StampedCommands()
    queue.add(200, 0.1)
    queue.add(300, 0.2)
    assert queue.due(350) == 0.2


def test_a_repeat_or_a_forgotten_command_leaves_the_commands_after_it():
    commanded = CommandedAccelerations(0.0005, PLANT)
    commanded.command(200, 0.1)
    commanded.command(400, 0.2)
    commanded.command(200, 0.1)                # sent again in case it was lost
    assert commanded.segments(0, 600) == [(200, 0.0), (200, 0.1), (200, 0.2)]
    commanded.forget_before(450)
    commanded.command(200, 0.1)                # older than anything held
    assert commanded.segments(450, 600) == [(150, 0.2)]
    commanded.command(400, 0.3)                # a new command from 400: replaces
    assert commanded.segments(450, 600) == [(150, 0.3)]


def test_the_prediction_is_14_over_each_piece_of_constant_acceleration():
    commanded = CommandedAccelerations(0.0005, PLANT)
    commanded.command(100, 0.2)
    start = np.array([0.1, 0.05, 0.01, -0.02])
    g1, h1 = discretize(PLANT.l, PLANT.g, 50 * 0.0005)
    g2, h2 = discretize(PLANT.l, PLANT.g, 150 * 0.0005)
    expected = g2 @ (g1 @ start) + h2 * 0.2
    np.testing.assert_allclose(commanded.predict(start, 50, 250), expected, rtol=1e-12)
    np.testing.assert_array_equal(commanded.predict(start, 50, 50), start)


def test_lateness_is_summarized_over_the_instants_of_a_move():
    lateness = CommandLateness()
    for instant, late_ms in ((0, -90.0), (200, -80.0), (400, 3.0), (600, -70.0), (5000, 50.0)):
        lateness.add(instant, late_ms)
    summary = lateness.summary(0, 600)
    assert summary['late_commands'] == 1 and summary['command_lateness_max_ms'] == 3.0
    assert summary['command_lateness_p50_ms'] == pytest.approx(-75.0)
    assert lateness.summary(10_000, 20_000)['command_lateness_p50_ms'] is None
