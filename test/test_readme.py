"""The README documents every parameter and topic of the code, and its shell examples run as written."""

import re
from pathlib import Path

import pytest

from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.topics import LOOP_TOPICS, PARAMETERS, PROGRESS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
DOCS = {path.name: path.read_text() for path in sorted((ROOT / "docs").glob("*.md"))}


def test_the_parameter_reference_is_the_schemas_and_every_topic_is_documented():
    """docs/parameters.md is what gyro_sim.tools.docs writes from the schema; docs/ros.md names every topic."""
    from gyro_sim.tools.docs import parameter_reference

    assert DOCS["parameters.md"] == parameter_reference(), "run: python -m gyro_sim.tools.docs"
    assert all(f"`{s.name}`" in DOCS["parameters.md"] for s in SCHEMA)
    missing = [t for t in [*(t.name for t in LOOP_TOPICS), PARAMETERS, PROGRESS] if f"`{t}`" not in DOCS["ros.md"]]
    assert not missing
    assert "make run" in README and "make test" in README


def test_the_readme_is_short_and_its_fences_are_closed():
    """≤ 300 lines (details in docs/), and every ``` fence alone on its line or opening a language."""
    assert len(README.splitlines()) <= 300
    for name, text in [("README.md", README), *DOCS.items()]:
        fences = [line for line in text.splitlines() if line.startswith("```")]
        assert len(fences) % 2 == 0, name
        assert all(line.rstrip() == "```" for line in fences[1::2]), name  # a closing fence carries no text
    for name, text in DOCS.items():  # links between the documents point at files that are there
        for target in __import__("re").findall(r"\]\(([a-z_]+\.md)", text):
            assert target in DOCS, (name, target)


def shell_blocks() -> list[str]:
    """The ```sh blocks of the README and docs/ that run gyro_loop's executables (not make, not the Dask one)."""
    blocks, inside, lines = [], False, []
    for line in "\n".join([README, *DOCS.values()]).splitlines():
        if line.startswith("```"):
            if inside and any(".venv/lib/gyro_loop/" in x for x in lines):
                blocks.append("\n".join(lines))
            inside, lines = line == "```sh", []
        elif inside:
            lines.append(line)
    return blocks


@pytest.mark.ros
def test_the_readme_examples_run_as_written(tmp_path):
    """Every README shell example that runs our executables, in a scratch directory, on a short horizon.

    The scratch directory has the repository's .venv and config; out/bags/ holds the two bags the
    examples read (recorded by gyro_run, 2 time units instead of the study's 40). The changes to
    the text: `-p horizon:=2.0` appended to the four nodes' arguments, the Monte Carlo example runs
    with `--members 2`, gyro_node for 1 s instead of 5.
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
        script = script.replace("gyro.duration:=5.0", "gyro.duration:=1.0")  # the live gyro: 1 s of wall time
        script = script.replace("ROS_DOMAIN_ID=42", f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}")
        out = subprocess.run(["bash", "-e", "-c", script + "\nwait"], cwd=tmp_path, capture_output=True, text=True,
                             env=env, timeout=300)
        assert out.returncode == 0, (block, out.stdout[-2000:], out.stderr[-2000:])
    assert (tmp_path / "bags" / "run1" / "metadata.yaml").is_file()
    assert (tmp_path / "out" / "reestimate" / "analysis" / "estimates_compare.png").is_file()
    assert (tmp_path / "out" / "mc" / "report.md").is_file()


def test_the_layout_names_every_module():
    """docs/layout.md, the one-line-per-module map, names each module of the three packages."""
    layout = (ROOT / "docs" / "layout.md").read_text()
    modules = [p for package in ("gyro_sim", "gyro_controller", "gyro_estimator")
               for p in (ROOT / package).rglob("*.py") if p.name != "__init__.py"]
    assert len(modules) > 50
    # a whole name: 'signals.py' inside 'error_signals.py' does not count
    named = [p for p in modules if re.search(rf"(?<![\w.]){re.escape(p.name)}", layout)]
    assert [str(p.relative_to(ROOT)) for p in modules if p not in named] == []
