"""Fuzzing the node graph (``./crane fuzz``, crane_bringup.fuzz): a short run in the suite.

hypothesis generates the messages; the README reports the full run of 10 000 per topic.
"""

from pathlib import Path

from crane_bringup.faults import Bench
from crane_bringup.fuzz import format_result, fuzz, ORDER

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_generated_messages_on_every_subscribed_topic_crash_nothing(tmp_path):
    result = fuzz(Bench(CONFIG, tmp_path), messages_per_topic=300)
    assert result.passed, format_result(result)
    assert set(result.sent) == set(ORDER) and min(result.sent.values()) == 300
    assert result.checked['cmd/force'] > 0 and result.checked['cmd/accel'] > 0
