"""Fixtures of the command-line tests: the repository's configuration, a small bag."""

from pathlib import Path

from geometry_msgs.msg import AccelStamped
import pytest
from rclpy.serialization import serialize_message

from crane_bag.qos import profile
from crane_bag.writer import BagWriter

CONFIG_DIR = Path(__file__).resolve().parents[3] / 'config'


@pytest.fixture(autouse=True)
def repository_config(monkeypatch):
    monkeypatch.setenv('CRANE_CONFIG_DIR', str(CONFIG_DIR))


@pytest.fixture
def config_dir() -> Path:
    return CONFIG_DIR


@pytest.fixture
def small_bag():
    """Return a writer of a bag of one command message at a path; it returns the path."""
    def write(path: Path) -> Path:
        writer = BagWriter(path)
        writer.add_topic('/cmd/accel', 'geometry_msgs/msg/AccelStamped', [profile()])
        writer.write('/cmd/accel', 1, serialize_message(AccelStamped()))
        writer.close()
        return path
    return write
