"""Progress displays: plain lines when the output is not a terminal (no carriage returns)."""

import io

from mckibben_env.experiments.progress import Progress


def test_a_redirected_display_writes_plain_lines_at_most_every_interval_and_at_the_end():
    stream = io.StringIO()
    with Progress(100, "tuning", "candidates", stream=stream, interval=3600) as display:
        for _ in range(100):
            display.update(1, best="0.5")
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    # The first update writes a line (the interval starts at the display's creation), then
    # none until the interval has passed, then the closing line.
    assert len(lines) == 2, lines
    assert lines[-1].startswith("tuning: 100 of 100 candidates (100%)") and "best 0.5" in lines[-1]


def test_a_disabled_display_writes_nothing():
    stream = io.StringIO()
    with Progress(10, "x", "steps", stream=stream, disable=True) as display:
        display.update(5)
    assert stream.getvalue() == ""
