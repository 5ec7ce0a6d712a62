"""``support.progress.Progress``: tqdm on a terminal, plain lines in logs (the trainer's too)."""

from __future__ import annotations

import io
import re

from fmvnet_core.support.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_one_line_at_the_end():
    stream = io.StringIO()
    progress = Progress(3, "replay bag", stream)
    for done in (1, 2, 3):
        progress.update(done)
    assert re.fullmatch(r"replay bag: 3/3 in \d+\.\d s\n", stream.getvalue())


def test_off_a_terminal_a_line_every_n_counts_with_the_status():
    stream = io.StringIO()
    progress = Progress(5, "epoch 2/3", stream, initial=1, every=2)
    for done in range(2, 6):
        progress.update(done, f"loss {done / 10:.1f}")
    lines = stream.getvalue().splitlines()
    assert lines[:2] == ["epoch 2/3: 2/5 loss 0.2", "epoch 2/3: 4/5 loss 0.4"]
    assert re.fullmatch(r"epoch 2/3: 5/5 loss 0\.5 in \d+\.\d s", lines[2]) and len(lines) == 3


def test_on_a_terminal_a_bar_with_the_status_closed_on_stop():
    stream = _Terminal()
    progress = Progress(10, "epoch 1/1", stream, initial=2, every=2)
    progress.update(3, "step 3/10 loss 1.234")
    progress.close()
    text = stream.getvalue()
    assert "epoch 1/1" in text and "3/10" in text and "step 3/10 loss 1.234" in text
    assert text.endswith("\n")  # the next line starts on its own
