"""The README documents every parameter and topic of the code, and its shell examples run as written."""

from pathlib import Path

from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.topics import LOOP_TOPICS, PARAMETERS, PROGRESS

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_readme_lists_every_parameter_and_topic():
    missing = [s.name for s in SCHEMA if f"`{s.name}`" not in README]
    missing += [t for t in [*(t.name for t in LOOP_TOPICS), PARAMETERS, PROGRESS] if f"`{t}`" not in README]
    assert not missing
    assert "make run" in README and "make test" in README


def shell_blocks() -> list[str]:
    """The README's ```sh blocks that run gyro_loop's executables (not make, not the multi-host Dask one)."""
    blocks, inside, lines = [], False, []
    for line in README.splitlines():
        if line.startswith("```"):
            if inside and any(".venv/lib/gyro_loop/" in x for x in lines):
                blocks.append("\n".join(lines))
            inside, lines = line == "```sh", []
        elif inside:
            lines.append(line)
    return blocks


def test_the_readme_examples_run_as_written(tmp_path):
    """Every README shell example that runs our executables, in a scratch directory, on a short horizon.

    The scratch directory has the repository's .venv and config; out/bags/ holds the two bags the
    examples read (recorded by gyro_run, 2 time units instead of the study's 40). The one change to
    the text: `-p horizon:=2.0` appended to the four nodes' arguments, and the Monte Carlo example runs
    with `--members 2`.
    """
    import os
    import subprocess

    repo = Path(__file__).resolve().parents[1]
    (tmp_path / ".venv").symlink_to(repo / ".venv")
    (tmp_path / "config").symlink_to(repo / "config")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(repo / ".venv"))
    run = repo / ".venv" / "lib" / "gyro_loop" / "gyro_run"
    for name, overlay in (("fig04_abc", []), ("fig04_abc_noise", [repo / "config/scenarios/fig04_abc_noise.yaml"])):
        subprocess.run([str(run), str(repo / "config/abc.yaml"), *map(str, overlay), "--horizon", "2.0", "--bag",
                        str(tmp_path / "out" / "bags" / name)], check=True, capture_output=True, env=env, timeout=120)
    blocks = shell_blocks()
    assert len(blocks) >= 5, blocks
    for block in blocks:
        script = block.replace('abc.yaml"', 'abc.yaml -p horizon:=2.0"')
        script = script.replace("--out out/mc", "--out out/mc --members 2")
        script = script.replace("ROS_DOMAIN_ID=42", f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}")
        out = subprocess.run(["bash", "-e", "-c", script + "\nwait"], cwd=tmp_path, capture_output=True, text=True,
                             env=env, timeout=300)
        assert out.returncode == 0, (block, out.stdout[-2000:], out.stderr[-2000:])
    assert (tmp_path / "bags" / "run1" / "metadata.yaml").is_file()
    assert (tmp_path / "out" / "reestimate" / "analysis" / "estimates_compare.png").is_file()
    assert (tmp_path / "out" / "mc" / "report.md").is_file()
