"""Progress bars (pipeline/jobs/progress.py): text, ETA, and silence off a terminal."""

from __future__ import annotations

import io

from pipeline.jobs import progress


def test_bar_line_counts_and_eta():
    b = progress.Bar(200, "cfg", "map", on=False)
    b.t0 = 0.0
    b.update(50)
    line = b.line(now=10.0)  # 50 in 10 s: 5 cfg/s, 150 left: 30 s
    assert line.startswith("map [######------------------] 50/200 cfg")
    assert "5 cfg/s" in line and line.endswith("ETA 30 s")
    b.update(150)
    assert b.line(now=20.0).endswith("ETA 0 s")
    b.done = 20
    assert b.line(now=3600.0).endswith("0.0056 cfg/s  ETA 9:00:00")  # 180 left at 1/180 cfg/s


def test_no_bar_when_quiet_or_not_a_terminal(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    progress.configure(False)
    assert not progress.enabled()  # a StringIO is not a terminal
    with progress.bar(10, "cfg") as b:
        b.update(10)
    assert err.getvalue() == ""

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert progress.enabled()
    with progress.bar(10, "cfg", "x") as b:
        b.update(10)
    assert "10/10 cfg" in tty.getvalue() and tty.getvalue().endswith("\n")
    progress.configure(True)
    assert not progress.enabled()
    progress.configure(False)
