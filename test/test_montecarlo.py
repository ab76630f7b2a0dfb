"""gyro_montecarlo: spec validation, reproducible members whatever the workers, Dask over TCP, the report."""

from __future__ import annotations

import csv
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIG

from gyro_sim.montecarlo.report import write_report
from gyro_sim.montecarlo.run import Engine, run_study
from gyro_sim.montecarlo.spec import load_spec, parse_spec
from gyro_sim.tools.montecarlo import main

SPEC = {
    "base": [str(CONFIG / "abc.yaml")],
    "seed": 11,
    "members": 6,
    "fixed": {"horizon": 1.0, "disturbance.noise_std": 1.0},
    "grid": {"law": ["abc", "park"]},
    "draw": {"variation.k_xx": {"uniform": [-0.2, 0.2]}, "variation.d_xy": {"uniform": [-0.2, 0.2]},
             "adaptation.gamma_omega": {"log_uniform": [50.0, 200.0]},
             "disturbance.seed": {"integers": [0, 1000000]}},
}


def write_spec(tmp_path: Path, **changes) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(SPEC | changes))
    return path


def read_table(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(("changes", "message"), [
    ({"draw": {"variation.kxx": {"uniform": [-0.2, 0.2]}}},
     "draw: unknown parameter 'variation.kxx' (closest known: 'variation.k_xx')"),
    ({"draw": {"variation.k_xx": {"uniform": [-2.0, 0.2]}}}, "parameter 'variation.k_xx' = -2.0"),
    ({"draw": {"variation.k_xx": {"gauss": [0.0, 0.1]}}}, "unknown distribution 'gauss'"),
    ({"draw": {"variation.k_xx": {"uniform": [0.2, -0.2]}}}, "low < high"),
    ({"grid": {"law": ["abc", "pid"]}}, "parameter 'law' = 'pid'"),
    ({"fixed": {"horizon": 1}}, "is not a double"),
    ({"criteria": {"rms_e1": {"max": 0.1}}}, "unknown metric 'rms_e1'"),
    ({"member": 3}, "unknown spec key 'member' (closest known: 'members')"),
    ({"fixed": {"horizon": 1.0, "law": "park"}}, "'law' is given twice"),
])
def test_a_bad_spec_exits_2_naming_what_is_wrong(tmp_path, capsys, changes, message):
    code = main([str(write_spec(tmp_path, **changes)), "--out", str(tmp_path / "out"), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and message in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(("args", "message"), [
    (["--scheduler", "not an address"], "--scheduler 'not an address' is not a scheduler address"),
    (["--out", "/proc/gyro_loop_x"], "--out /proc/gyro_loop_x: cannot write there"),
])
def test_a_bad_scheduler_or_out_exits_2_in_one_line(tmp_path, capsys, args, message):
    argv = [str(write_spec(tmp_path)), "--out", str(tmp_path / "out"), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_a_normal_draw_outside_the_range_is_caught_before_any_run(tmp_path):
    spec = parse_spec(SPEC | {"draw": {"variation.k_xx": {"normal": [0.0, 5.0]}}}, tmp_path)
    with pytest.raises(ValueError, match=r"member \d+: parameter 'variation.k_xx'"):
        run_study(spec)


@pytest.mark.slow
def test_members_do_not_depend_on_the_chunking_or_the_workers(tmp_path):
    """The same table, byte for byte, whatever the chunks and the workers.

    One thread with chunks of 12, two threads with chunks of 5, a 2-process LocalCluster with chunks of 7.
    """
    spec = load_spec(write_spec(tmp_path))
    tables = []
    for name, engine, chunk in (("one", Engine(workers=1), 12), ("threads", Engine(workers=2), 5),
                                ("cluster", Engine(workers=2, processes=True), 7)):
        write_report(run_study(spec, engine, chunk=chunk), spec, tmp_path / name, name, 1.0)
        tables.append((tmp_path / name / "members.csv").read_bytes())
    assert tables[1] == tables[0] and tables[2] == tables[0]
    a = tmp_path / "one"

    rows = read_table(a / "members.csv")
    assert len(rows) == 12 and [r["member"] for r in rows] == [str(i) for i in range(12)]
    # Each member's draws are its own: a spec with more members keeps the first ones' parameters.
    more = load_spec(write_spec(tmp_path, members=9))
    assert more.member(0).overrides == spec.member(0).overrides
    assert len({r["variation.k_xx"] for r in rows}) == 12


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_the_scheduler_path_on_a_cluster_started_from_the_command_line(tmp_path, prefix):
    """`dask scheduler` and two `dask worker` processes on localhost (TCP): the same table as in-process."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).parent / "dask")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(1.0)
        procs += [subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(2)]
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        spec = write_spec(tmp_path)
        tool = prefix / "lib" / "gyro_loop" / "gyro_montecarlo"
        out = subprocess.run([str(tool), str(spec), "--out", str(tmp_path / "tcp"), "--scheduler", address,
                              "--chunk", "4"], capture_output=True, text=True, timeout=180)
        assert out.returncode == 0, out.stderr
        assert f"Dask cluster at {address}" in out.stderr and "members 12/12" in out.stderr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    local = tmp_path / "local"
    assert main([str(spec), "--out", str(local), "--workers", "1"]) == 0
    assert (tmp_path / "tcp" / "members.csv").read_bytes() == (local / "members.csv").read_bytes()


@pytest.mark.ros
def test_the_report_and_a_worst_member_rerun_through_the_graph(tmp_path, mplcleanup):
    """The worst member's command re-runs it through the ROS graph; its metrics equal the table's row."""
    from gyro_sim.graph import run_graph
    from gyro_sim.loop.metrics import summarize

    out = tmp_path / "study"
    assert main([str(write_spec(tmp_path)), "--out", str(out), "--workers", "1"]) == 0
    report = (out / "report.md").read_text()
    assert "| law=abc | 6 |" in report and "| law=park | 6 |" in report and "## Worst members" in report
    for figure in ("ecdf.png", "omega_error_vs_parameters.png"):
        assert (out / figure).stat().st_size > 20_000
    command = next(line for line in report.splitlines() if "`gyro_run " in line).strip().strip("`").split()
    files = [Path(a) for a in command[1:command.index("--bag")]]
    member = int(files[-1].stem.split("_")[1])
    row = read_table(out / "members.csv")[member]
    run = run_graph(files)
    m = summarize(run.trajectory, run.cfg)
    assert float(row["rms_e1_x"]) == pytest.approx(m.rms_e1[0], rel=1e-12)
    assert float(row["omega_error_rel"]) == pytest.approx(m.estimates.omega_z.relative_error, rel=1e-12)
    assert float(row["peak_u_y"]) == m.peak_u[1]
    assert np.isfinite(float(row["k_error_max_rel"]))


def test_a_diverging_member_is_flagged_in_the_table_and_listed_first(tmp_path, mplcleanup):
    """γ = 1e4 on one grid point diverges in every member; the other point's members are unaffected."""
    spec = write_spec(tmp_path, members=3, grid={"adaptation.gamma_d": [100.0, 1e4]})
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 0
    rows = read_table(out / "members.csv")
    assert [r["diverged"] for r in rows] == ["0.0"] * 3 + ["1.0"] * 3
    assert all(float(r["diverged_at"]) > 0 and r["rms_e1_x"] == "nan" and r["success"] == "0" for r in rows[3:])
    assert all(float(r["rms_e1_x"]) > 0 for r in rows[:3])
    report = (out / "report.md").read_text()
    assert "| adaptation.gamma_d=10000.0 | 3 | 0.0 % (0.0–56.2) | 3 |" in report  # Wilson: 0 of 3
    first = next(line for line in report.splitlines() if line.startswith("- member "))
    assert "diverged True" in first


def test_a_study_too_large_to_enumerate_is_refused_before_anything_runs(tmp_path, capsys):
    """Nine axes of ten values are 10⁹ grid points (issue 23, case 9: accepted, then hung): refused at once."""
    grid = {"law": ["abc", "park"], "robust.rho": [float(r) for r in range(10)],
            **{f"variation.{n}": [0.01 * i for i in range(10)] for n in ("k_xx", "k_yy", "k_xy", "d_xx", "d_yy",
                                                                          "d_xy")},
            "adaptation.gamma_d": [10.0 * (i + 1) for i in range(10)]}
    start = time.monotonic()
    code = main([str(write_spec(tmp_path, grid=grid, draw={})), "--out", str(tmp_path / "out"), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "the study has 200,000,000 grid points × 6 members" in err and "at most 10,000,000" in err, err
    assert time.monotonic() - start < 5.0
    assert not (tmp_path / "out").exists()


def test_out_keeps_foreign_and_linked_files_and_replaces_an_earlier_study(tmp_path, capsys):
    """--out: another file there or a symlink where the study writes: exit 2, untouched; an earlier study: replaced."""
    spec = write_spec(tmp_path, members=1)
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 2
    assert "holds files that are not a study's (notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine" and not (out / "members.csv").exists()
    (out / "notes.txt").unlink()
    target = tmp_path / "elsewhere.csv"
    target.write_text("keep")
    (out / "members.csv").symlink_to(target)
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 2
    assert "members.csv is a symbolic link" in capsys.readouterr().err and target.read_text() == "keep"
    (out / "members.csv").unlink()
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert f"replacing the earlier study in {out}" in capsys.readouterr().err
    assert len(read_table(out / "members.csv")) == 2


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_keeps_what_finished_and_exits_130(tmp_path, workers):
    """SIGINT in the middle (chunks of 2): one line, exit 130, the finished members' table and report.

    With two threads a running chunk stops after its chunk of steps; the finished chunks' rows are kept.
    """
    import signal

    spec = write_spec(tmp_path, members=200, fixed={"horizon": 20.0, "disturbance.noise_std": 1.0})
    proc = subprocess.Popen([sys.executable, "-m", "gyro_sim.tools.montecarlo", str(spec), "--out",
                             str(tmp_path / "out"), "--workers", workers, "--chunk", "2"],
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    for line in proc.stderr:  # the first progress line: some chunks have finished
        if line.startswith("members "):
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = [x for x in err.strip().splitlines() if x and not x.startswith("members ")]
    assert len(lines) == 1 and "gyro_montecarlo: interrupted: " in lines[0] and "of 400 members finished" in lines[0]
    assert "Traceback" not in err
    rows = read_table(tmp_path / "out" / "members.csv")
    assert 2 <= len(rows) < 400 and len(rows) % 2 == 0
    report = (tmp_path / "out" / "report.md").read_text()
    # it said "200 per grid point × 2" and showed a point that never ran as 0.0 % success (issue 36)
    assert report.startswith("# Monte Carlo study (stopped)")
    assert f"**Stopped: {len(rows)} of 400 members ran**" in report
    for point, label in enumerate(("law=abc", "law=park")):
        ran = sum(int(r["point"]) == point for r in rows)
        assert (f"| {label} | 0 | not run |" in report) == (ran == 0), (label, ran)
