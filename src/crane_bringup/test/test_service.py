"""The restart backoff of ./crane up and the bags of a restarted recorder."""

from crane_bringup.service import Backoff, BACKOFF_CAP_S, BACKOFF_FIRST_S, next_bag, STABLE_S


def test_the_backoff_doubles_per_death_in_a_row_up_to_its_cap():
    backoff, now, waits = Backoff(started=0.0), 0.0, []
    for _ in range(6):
        now += 1.0                          # each restart dies a second after it started
        waits.append(backoff.died(now))
        assert backoff.due == now + waits[-1]
        now = backoff.due
        backoff.restarted(now)
    assert waits == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0] and BACKOFF_CAP_S == 8.0
    assert backoff.restarts == 6


def test_a_node_that_stayed_up_starts_the_backoff_again():
    backoff = Backoff(started=0.0)
    backoff.died(1.0)
    backoff.restarted(1.5)
    assert backoff.died(2.0) == 2 * BACKOFF_FIRST_S
    backoff.restarted(3.0)
    assert backoff.died(3.0 + STABLE_S) == BACKOFF_FIRST_S


def test_a_restarted_recorder_writes_the_first_bag_name_not_taken(tmp_path):
    first = tmp_path / 'bag'
    assert next_bag(first) == tmp_path / 'bag_1'
    (tmp_path / 'bag_1').mkdir()
    assert next_bag(first) == tmp_path / 'bag_2'
