"""One progress bar (servogen.util.progress) for the simulator's samples and the sweep's runs."""

from servogen.util.progress import progress_bar


def test_off_unless_enabled_or_on_a_terminal(monkeypatch):
    import sys

    assert progress_bar(False, 10_000, "x") is None
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert progress_bar(None, 10_000, "x") is None


def test_auto_only_above_the_threshold_on_a_terminal(monkeypatch):
    import io
    import sys

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", Tty())
    assert progress_bar(None, 4000, "simulate", unit="sample", auto_above=5000) is None
    bar = progress_bar(None, 6000, "simulate", unit="sample", auto_above=5000, leave=False)
    assert bar is not None and bar.total == 6000
    bar.close()
    bar = progress_bar(True, 24, "sweep", unit="run", initial=5, postfix="failed 0")
    assert bar.n == 5 and bar.unit == "run"
    bar.close()


def test_the_loop_and_the_sweep_call_it():
    from pathlib import Path

    import servogen

    root = Path(servogen.__file__).parent
    for f in ("sim/loop.py", "sweep/run.py"):
        text = (root / f).read_text()
        assert "from servogen.util.progress import progress_bar" in text, f
        assert "from tqdm" not in text, f
