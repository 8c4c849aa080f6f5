from crane_bringup.rerun_recording import first_lost_sample


def test_a_gap_in_the_recorded_measurements_is_found_and_repeats_are_not_gaps():
    assert first_lost_sample([0, 10, 10, 20, 30], 10) is None      # 10 repeated: waiting
    assert first_lost_sample([0, 10, 40, 50, 70], 10) == 20         # 20 and 30 not recorded
    assert first_lost_sample([], 10) is None
