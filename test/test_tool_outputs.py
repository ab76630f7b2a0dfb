"""Every tool ends in one line on a bad output path, and never deletes what it did not write."""

from pathlib import Path

import pytest

from gyro_sim.tools import analyze, characterize, simulate

ABC = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run"
    assert simulate.main([str(ABC), "--horizon", "0.2", "--bag", str(path), "--quiet"]) == 0
    return path


@pytest.mark.parametrize("where", ["file", "proc", "under_a_file"])
def test_gyro_analyze_refuses_an_out_it_cannot_write(bag, tmp_path, capsys, where):
    target = {"file": tmp_path / "f", "proc": Path("/proc/gyro_loop_x"), "under_a_file": tmp_path / "f" / "x"}[where]
    (tmp_path / "f").write_text("mine")
    assert analyze.main([str(bag), "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gyro_analyze: error: --out ") and len(err.strip().splitlines()) == 1, err
    assert (tmp_path / "f").read_text() == "mine"


@pytest.mark.parametrize("where", ["the bag", "in the bag", "the compared bag"])
def test_gyro_analyze_writes_nothing_into_a_bag(bag, tmp_path, capsys, where):
    """``--out`` at (or in) the bag analysed or compared: one line, exit 2, the bag's files as they were.

    It wrote metrics.json and the figures into the bag's directory. A directory that holds the bag is fine.
    """
    before = sorted(p.name for p in bag.iterdir())
    if where == "the compared bag":
        other = tmp_path / "other"
        assert simulate.main([str(ABC), "--horizon", "0.2", "--bag", str(other), "--quiet"]) == 0
        out, args = bag, [str(other), "--compare", str(bag)]
    else:
        out, args = (bag if where == "the bag" else bag / "analysis"), [str(bag)]
    assert analyze.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gyro_analyze: error: --out {out} is the bag ") and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in bag.iterdir()) == before
    assert analyze.main([*args, "--out", str(bag.parent / f"beside {where}")]) == 0  # in the bag's parent: fine
    assert sorted(p.name for p in bag.iterdir()) == before


@pytest.mark.parametrize("workers", ["0", "-3"])
def test_gyro_characterize_refuses_workers_below_one_before_any_work(tmp_path, capsys, workers):
    assert characterize.main(["--out", str(tmp_path / "out"), "--quick", "--workers", workers]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"gyro_characterize: error: --workers {workers}: allowed: >= 1"
    assert not (tmp_path / "out" / "bags").exists()


def test_gyro_characterize_refuses_a_file_as_out_and_keeps_the_users_files(tmp_path, capsys):
    (tmp_path / "f").write_text("mine")
    assert characterize.main(["--out", str(tmp_path / "f"), "--quick"]) == 2
    assert "is a file" in capsys.readouterr().err
    mine = tmp_path / "out" / "bags" / "gradient_sf_-100" / "notes.txt"
    mine.parent.mkdir(parents=True)
    mine.write_text("mine")
    assert characterize.main(["--out", str(tmp_path / "out"), "--quick", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "is not a bag of an earlier run" in err and len(err.strip().splitlines()) == 2, err  # the [method] line
    assert mine.read_text() == "mine"
    # side by side: the same one error line (the methods' own lines come from the worker processes)
    assert characterize.main(["--out", str(tmp_path / "out"), "--quick", "--workers", "2"]) == 2
    err = capsys.readouterr().err
    assert err.strip().endswith("move it away or choose another --out") and "Traceback" not in err, err
    assert mine.read_text() == "mine"


@pytest.mark.ros
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_gyro_run_stopped_by_a_signal_finishes_its_bag_and_says_so(tmp_path, prefix, sig):
    """SIGINT and SIGTERM end the run between steps: one line, exit 130, the bag finished.

    The handler only sets a flag (raising in it could cut the recorder mid-chunk); a timer among the
    callbacks ends the run between steps, since a busy in-process lockstep keeps the spin from returning.
    """
    import signal
    import subprocess
    import time

    from gyro_sim.bag.reader import load_run

    bag = tmp_path / "bag"
    proc = subprocess.Popen([str(prefix / "lib" / "gyro_loop" / "gyro_run"), str(ABC), "--horizon", "1000",
                             "--bag", str(bag)], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while sum(p.stat().st_size for p in bag.glob("*.mcap")) < 200_000:  # the loop runs, the bag fills
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert f"gyro_run: interrupted; the bag {bag} holds the steps recorded before it" in err
    assert "Traceback" not in err
    run = load_run(bag)  # finished: metadata written, readable without recovery
    assert not run.complete and 0 < len(run.trajectory.time) < run.cfg.steps


def test_gyro_run_refuses_a_run_it_would_keep_in_memory_beyond_its_bound(capsys):
    """`gyro_run --horizon 1e6 --bag` refuses, before it starts, a run it would keep in memory (~93 B a step)."""
    from gyro_sim.tools import run

    assert run.main([str(ABC), "--horizon", "1e6", "--bag", "/nonexistent/bag"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gyro_run: error: 1000000000 steps: this process keeps the whole run") and \
        "gyro_simulate" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.ros
def test_gyro_run_reports_its_progress_every_second(prefix):
    """A progress line every second of wall time, with the EventsExecutor (the default) too.

    A 1 s timer among the callbacks prints it: a spin that returns between steps does not while the loop is busy.
    """
    import re
    import subprocess

    # 60,000 steps: > 2 s of wall time at the graph's ~19,000 steps/s on a quiet machine (~14 s at 4,400)
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_run"), str(ABC), "--horizon", "60"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    wall = float(re.search(r"steps of dt = 0.001 in ([0-9.]+) s", out.stdout).group(1))
    lines = re.findall(r"step +\d+/60000 \( *[0-9.]+ %\) +\d+ steps/s", out.stderr)
    assert len(lines) >= max(int(wall) - 1, 1), (wall, out.stderr)


def test_every_tool_ends_a_ctrl_c_or_sigterm_in_one_line_with_exit_130(capsys):
    """gyro_analyze, gyro_characterize and gyro_reproduce end a Ctrl-C or SIGTERM in one line, exit 130.

    The real signals, sent to this process inside a wrapped main; every tool's main is wrapped (those that
    stop more finely, gyro_run, gyro_simulate and gyro_montecarlo, handle it themselves).
    """
    import os
    import signal

    from gyro_sim.tools import replay, reproduce
    from gyro_sim.tools.cli import interruptible

    for sig in (signal.SIGINT, signal.SIGTERM):
        @interruptible("gyro_x")
        def main(argv=None, sig=sig):
            os.kill(os.getpid(), sig)
            raise AssertionError("the signal did not stop it")

        assert main([]) == 130
        err = capsys.readouterr().err
        assert err == "gyro_x: interrupted; what it wrote so far may be incomplete\n", err
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # given back
    for tool in (analyze, characterize, reproduce, replay):
        assert hasattr(tool.main, "__wrapped__"), tool.__name__


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_while_a_program_still_imports_ends_it_in_one_line(tmp_path, sig):
    """``tools.entry.run`` imports a program under a one-line handler (a real process, a real signal).

    A Ctrl-C in a program's first 1–4 s (numpy, numba, rclpy, matplotlib importing) is one line, not a
    traceback from inside an import. Here the program's import waits until the signal comes.
    """
    import os
    import signal
    import subprocess
    import sys

    import gyro_sim

    (tmp_path / "slow_program.py").write_text("import sys, time\nprint('importing', file=sys.stderr, flush=True)\n"
                                              "time.sleep(60)\n\ndef main():\n    return 0\n")
    code = ("import sys\nfrom gyro_sim.tools import entry\nentry.PROGRAMS['slow'] = 'slow_program'\n"
            "sys.exit(entry.run('slow'))\n")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(
                                [str(tmp_path), str(Path(gyro_sim.__file__).parents[1])])})
    try:
        assert proc.stderr is not None and proc.stderr.readline() == "importing\n"
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130 and err == f"slow: interrupted while starting ({sig})\n", (proc.returncode, err)


def test_every_executable_starts_through_the_signal_safe_entry():
    """setup.py's console scripts are exactly ``tools.entry.PROGRAMS``, each a module with a ``main``."""
    import importlib.util
    import re

    from gyro_sim.tools import entry

    setup = (Path(__file__).resolve().parents[1] / "setup.py").read_text()
    scripts = dict(re.findall(r'"(\w+) = ([\w.:]+)"', setup))
    assert scripts == {name: f"gyro_sim.tools.entry:{name}" for name in entry.PROGRAMS}
    assert all(importlib.util.find_spec(module) is not None and callable(getattr(entry, name))
               for name, module in entry.PROGRAMS.items())
