"""The progress bars: drawn on a terminal (stderr a pty), nothing at all off one."""

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios

SCRIPT = ('from crane_bringup.progress import bar, following, say\n'
          'import time\n'
          'for n in bar(range(3), "cases", unit="case"):\n'
          '    say(f"line {n}")\n'
          'reached = [0.0]\n'
          'with following("move", 2.0, "s", lambda: reached[0]):\n'
          '    for step in range(1, 5):\n'
          '        reached[0] = 0.5 * step\n'
          '        time.sleep(0.25)\n')


def run_with_stderr(stderr) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', SCRIPT], stdout=subprocess.PIPE,
                          stderr=stderr, timeout=60)


def read_all(descriptor: int) -> bytes:
    """Read what the pty holds until it has been quiet for a second."""
    data = b''
    while select.select([descriptor], [], [], 1.0)[0]:
        try:
            chunk = os.read(descriptor, 4096)
        except OSError:               # the other end closed
            break
        if not chunk:
            break
        data += chunk
    return data


def test_the_bar_is_shown_on_a_terminal_with_the_count_and_the_lines_above_it():
    controller, terminal = pty.openpty()
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 100, 0, 0))  # 100 wide
    try:
        finished = run_with_stderr(terminal)
        shown = read_all(controller).decode()
    finally:
        os.close(terminal)
        os.close(controller)
    assert finished.returncode == 0
    # the description, the count of the total, elapsed<left and the rate
    assert 'cases:' in shown and '/3 [00:00<' in shown and 'case/s' in shown
    # a followed quantity, polled: its value of the total in its unit
    assert 'move:' in shown and '/2.0 s [' in shown
    assert finished.stdout.decode().splitlines() == ['line 0', 'line 1', 'line 2']


def test_off_a_terminal_the_bar_is_silent_and_the_lines_are_plain():
    finished = run_with_stderr(subprocess.PIPE)
    assert finished.returncode == 0 and finished.stderr == b''
    assert finished.stdout.decode().splitlines() == ['line 0', 'line 1', 'line 2']
