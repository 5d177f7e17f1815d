"""The training loop's end: ranks leave together, and a hung process-group teardown ends the process cleanly."""

import subprocess
import sys
import textwrap
import time

from pianoverse.train import loop


class _Accelerator:
    def __init__(self, processes: int, teardown_s: float = 0.0) -> None:
        self.num_processes = processes
        self.teardown_s = teardown_s
        self.calls: list[str] = []

    def wait_for_everyone(self) -> None:
        self.calls.append("barrier")

    def end_training(self) -> None:
        time.sleep(self.teardown_s)
        self.calls.append("end")


def test_ranks_meet_at_a_barrier_before_the_teardown():
    for processes in (1, 2):
        acc = _Accelerator(processes)
        loop._end_training(acc, timeout_s=5.0)
        assert acc.calls == ["barrier", "end"]


def test_a_teardown_that_returns_in_time_leaves_the_process_running():
    acc = _Accelerator(2, teardown_s=0.2)
    loop._end_training(acc, timeout_s=0.5)
    time.sleep(0.6)  # past the watchdog's time: it was cancelled, or this test would not reach its assert
    assert acc.calls == ["barrier", "end"]


def test_a_hung_teardown_exits_with_status_0_and_says_why():
    code = textwrap.dedent(
        """
        import time
        from pianoverse.train import loop

        class Hung:
            num_processes = 2
            def wait_for_everyone(self): pass
            def end_training(self): time.sleep(60)

        loop._end_training(Hung(), timeout_s=0.5)
        print("not reached")
        """
    )
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - t0 < 20
    assert "not reached" not in proc.stdout
    assert "teardown did not end within 0.5 s" in proc.stderr
