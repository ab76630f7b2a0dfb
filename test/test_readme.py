"""The README documents every parameter and topic of the code, so the two cannot drift apart."""

from pathlib import Path

from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.topics import LOOP_TOPICS, PARAMETERS, PROGRESS

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_readme_lists_every_parameter_and_topic():
    missing = [s.name for s in SCHEMA if f"`{s.name}`" not in README]
    missing += [t for t in [*(t.name for t in LOOP_TOPICS), PARAMETERS, PROGRESS] if f"`{t}`" not in README]
    assert not missing
    assert "make run" in README and "make test" in README
