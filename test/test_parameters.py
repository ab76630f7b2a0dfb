"""Bad parameters: the node exits non-zero before any step, naming the parameter and the range."""

from pathlib import Path

import pytest
from helpers import finish, start_node

from gyro_sim.core.parameters import ParameterError
from gyro_sim.loop.config import LoopConfig

CASES = [
    # (node, YAML block, parameter named in the error)
    ("plant_node", "/**", "dt: 0.0", "dt"),
    ("controller_node", "/**", "dt: -0.001", "dt"),
    ("plant_node", "/**", "dt: 1", "dt"),  # an int where a double is declared
    ("estimator_node", "/**", "gains:\n      c1: [20.0, 1.0, 0.0, 20.0]", "gains.c1"),  # not symmetric
    ("controller_node", "controller_node", "gains:\n      c2: [-20.0, 0.0, 0.0, 20.0]", "gains.c2"),  # negative
    ("controller_node", "controller_node", "robust:\n      rho: -1.0", "robust.rho"),
    ("estimator_node", "estimator_node", "adaptation:\n      gamma_k: -5.0", "adaptation.gamma_k"),
    ("plant_node", "/**", "reference:\n      frequency: [6.17, .nan]", "reference.frequency"),
    ("plant_node", "plant_node", "initial:\n      position: [0.0, 0.0, 0.0]", "initial.position"),
    ("plant_node", "plant_node", "variation:\n      spring: .nan", "variation.spring"),
    ("controller_node", "controller_node", "law: pid", "law"),
    ("plant_node", "/**", "horizon: 1.0005\n    dt: 0.001", "horizon"),
    ("estimator_node", "estimator_node", "estimator:\n      method: particle_filter", "estimator.method"),
    ("estimator_node", "estimator_node", "estimator:\n      forgetting: 1.5", "estimator.forgetting"),
    ("estimator_node", "estimator_node", "estimator:\n      prior_stddev: [1.0, 1.0, 0.0, 100.0]",
     "estimator.prior_stddev"),
    ("controller_node", "controller_node", "law: dull\n    correction:\n      gamma: [1.0, 1.0, 1.0]",
     "correction.gamma"),
    ("plant_node", "plant_node", "rate:\n      profile: wobble", "rate.profile"),
    ("plant_node", "plant_node", "rate:\n      frequency: -50.0", "rate.frequency"),
    ("plant_node", "plant_node", "rate:\n      sweep: [10.0]", "rate.sweep"),
    ("estimator_node", "estimator_node", "imu:\n      rate: -1.0", "imu.rate"),
]


def _bad_file(tmp_path: Path, block: str, body: str) -> Path:
    key = "/**" if block == "/**" else block
    path = tmp_path / "bad.yaml"
    path.write_text(f"{key}:\n  ros__parameters:\n    {body}\n")
    return path


ABC = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"


def _installed_prefix() -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("gyro_loop"))


@pytest.fixture(scope="module")
def refusals(tmp_path_factory) -> dict[int, tuple[int, str]]:
    """Every case of ``CASES`` started at once: (exit code, stderr) by index.

    A refused peer listens 5 s for a plant to tell (``REFUSAL_WAIT``) before it exits; in turn the cases took
    ~6 s each, together they take about one.
    """
    tmp = tmp_path_factory.mktemp("refusals")
    procs = []
    for i, (node, block, body, _) in enumerate(CASES):
        (tmp / str(i)).mkdir()
        procs.append(start_node(_installed_prefix(), node, [ABC, _bad_file(tmp / str(i), block, body)]))
    return dict(enumerate(finish(procs, timeout=60)))


@pytest.mark.ros
@pytest.mark.parametrize("index", range(len(CASES)), ids=[c[3] + ":" + c[2].split()[-1] for c in CASES])
def test_node_rejects_bad_parameter(refusals, index):
    name = CASES[index][3]
    code, err = refusals[index]
    assert code == 2, err
    assert f"'{name}'" in err and "allowed:" in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("node,block,body,name", CASES, ids=[c[3] for c in CASES])
def test_core_loop_rejects_the_same_files(abc_yaml, tmp_path, node, block, body, name):
    with pytest.raises(ParameterError, match=f"'{name}'|{name}"):
        LoopConfig.from_files(abc_yaml, _bad_file(tmp_path, block, body))


UNKNOWN = [
    # (node, file text or None, ros args, what the one line says)
    ("controller_node", "controller_node:\n  ros__parameters:\n    gains:\n      c3: [1.0, 0.0, 0.0, 1.0]\n", (),
     "unknown parameter 'gains.c3' (closest known: 'gains.c2')"),
    ("plant_node", None, ("-p", "substep:=2"), "unknown parameter 'substep' (closest known: 'substeps')"),
    ("plant_node", "plantnode:\n  ros__parameters:\n    substeps: 2\n", (),
     "unknown node block 'plantnode' (closest known: 'plant_node')"),
    ("estimator_node", "/**:\n  ros__parameters:\n    horizon: [1.0\n", (), "not a YAML file"),
    ("plant_node", "- dt: 0.001\n", (), "a parameter file is a mapping of node names, not a list"),
    ("recorder_node", "missing", (), "cannot read the parameter file"),
    # rcl kept the file's double for a -p of another type: ρ = 0 without a word
    ("controller_node", None, ("-p", "robust.rho:=abc"), "-p robust.rho:=abc: parameter 'robust.rho' = 'abc'"),
    ("plant_node", None, ("-p", "dt:=abc"), "-p dt:=abc: parameter 'dt' = 'abc'"),
    ("controller_node", None, ("-p", "robust.rho:=2"), "-p robust.rho:=2: parameter 'robust.rho' = 2"),
]


@pytest.fixture(scope="module")
def unknowns(tmp_path_factory) -> dict[int, tuple[int, str]]:
    """Every case of ``UNKNOWN`` started at once (as ``refusals``): (exit code, stderr) by index."""
    tmp = tmp_path_factory.mktemp("unknowns")
    procs = []
    for i, (node, text, ros_args, _) in enumerate(UNKNOWN):
        params = [ABC]
        if text is not None:
            path = tmp / f"extra{i}.yaml"
            if text != "missing":
                path.write_text(text)
            params.append(path)
        procs.append(start_node(_installed_prefix(), node, params, ros_args=ros_args))
    return dict(enumerate(finish(procs, timeout=60)))


@pytest.mark.ros
@pytest.mark.parametrize("index", range(len(UNKNOWN)), ids=[u[3].split(" (")[0] for u in UNKNOWN])
def test_unknown_names_and_bad_files_exit_2_in_one_line(unknowns, index):
    """An undeclared name or a bad params file is one error line naming it, exit 2 (not silence, not a traceback)."""
    message = UNKNOWN[index][3]
    code, err = unknowns[index]
    assert code == 2 and message in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.ros
def test_a_command_line_p_takes_effect_or_the_node_says_why_not(abc_yaml, prefix, tmp_path):
    """`--params-file config/abc.yaml -p robust.rho:=2.0` runs with rho = 2.

    config/abc.yaml keeps its values in '/**', which a later -p overrides; a node-specific block
    still beats -p (rcl), and the node then says so in one line.
    """
    args = ("-p", "robust.rho:=2.0", "-p", "law:=park", "-p", "lockstep.startup_timeout:=1.0")
    [(_, err)] = finish([start_node(prefix, "controller_node", [abc_yaml], ros_args=args)], timeout=20)
    assert "law park" in err and "rho = 2" in err and "did not take effect" not in err, err
    own = tmp_path / "own.yaml"
    own.write_text("controller_node:\n  ros__parameters:\n    robust:\n      rho: 0.5\n")
    [(_, err)] = finish([start_node(prefix, "controller_node", [abc_yaml, own], ros_args=args)], timeout=20)
    assert "-p robust.rho:=2.0 did not take effect: robust.rho = 0.5 comes from a params file" in err, err
    assert "rho = 0.5" in err and "law park" in err


def test_a_huge_parameter_file_is_refused_at_once_in_one_line(tmp_path):
    """A 5 MB file (issue 23, case 13: 220 s and 750 MB before its error): refused in well under a second."""
    import subprocess
    import sys
    import time

    big = tmp_path / "big.yaml"
    big.write_text("/**:\n  ros__parameters:\n    horizon: 1.0\n" + "# padding\n" * 500_000)
    assert big.stat().st_size > 5e6
    start = time.monotonic()
    with pytest.raises(ParameterError, match=r"big.yaml: the parameter file is 5.0 MB; allowed: at most 1 MiB"):
        LoopConfig.from_files(big)
    assert time.monotonic() - start < 1.0
    out = subprocess.run([sys.executable, "-m", "gyro_sim.tools.simulate", str(big)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
