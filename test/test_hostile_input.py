"""Issue 36: inputs that made a tool hang, lie or destroy a file — each one line and an exit code now.

No DDS here: the tools in-process, bags written by the compiled loop (``gyro_simulate --bag``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
import yaml
from conftest import CONFIG

from gyro_sim.core.parameters import ParameterError
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.tools.analyze import main as gyro_analyze
from gyro_sim.tools.montecarlo import main as gyro_montecarlo
from gyro_sim.tools.simulate import main as gyro_simulate

ABC = CONFIG / "abc.yaml"


def anchors(indent: str) -> list[str]:
    """Nine nested anchors, ``a`` … ``i``: ``*i`` expands to 9⁹ strings."""
    lines = [indent + "a: &a [" + ", ".join(['"lol"'] * 9) + "]"]
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"{indent}{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return lines


def alias_bomb(path: Path) -> Path:
    """449 bytes: the anchors in another node's block, the alias on a known parameter (issue 36's file)."""
    lines = ["other_node:", "  ros__parameters:", *anchors("    "), "/**:", "  ros__parameters:", "    law: *i"]
    path.write_text("\n".join(lines) + "\n")
    return path


def one_line(err: str, prog: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), err
    return lines[0]


@pytest.mark.parametrize("where", ["params file", "spec fixed", "spec base"])
def test_a_yaml_alias_is_refused_before_anything_walks_it(tmp_path, capsys, where):
    """Hung with 1.7 GB in 25 s (the validator repr()'d the expanded value): refused in one line within a second."""
    bomb = alias_bomb(tmp_path / "bomb.yaml")
    start = time.monotonic()
    if where == "params file":
        code, prog = gyro_simulate([str(ABC), str(bomb)]), "gyro_simulate"
    else:
        spec = tmp_path / "spec.yaml"
        if where == "spec base":
            spec.write_text(f"base: [{ABC}, {bomb}]\nmembers: 2\n")
        else:
            spec.write_text("\n".join(["grid:", "  law: [abc]", "draw:", *anchors("  "), f"base: [{ABC}]",
                                       "fixed:", "  law: *i"]) + "\n")
        code, prog = gyro_montecarlo([str(spec), "--out", str(tmp_path / "out"), "--workers", "1"]), "gyro_montecarlo"
    err = capsys.readouterr().err
    assert code == 2 and "a YAML alias (*" in one_line(err, prog), err
    assert time.monotonic() - start < 1.0
    assert not (tmp_path / "out").exists()


def test_a_value_in_an_error_is_shown_in_one_short_line():
    with pytest.raises(ParameterError) as refused:
        SCHEMA.resolve([("law", [["x" * 1000] * 1000] * 1000)])
    message = str(refused.value)
    assert "\n" not in message and len(message) < 300 and "…" in message, message


def test_an_alias_in_a_bags_document_is_refused(tmp_path, capsys):
    """The bomb in a bag's run_parameters: gyro_analyze hung with 2.3 GB in 30 s; now one line, exit 2."""
    from rosbags.rosbag2 import Reader, Writer

    from gyro_sim.bag.connections import encode_string

    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "0.05", "--bag", str(bag), "--quiet"]) == 0
    forged = tmp_path / "forged"
    document = "\n".join(["node: /plant_node", "group: plant", "run: r", "parameters:", *anchors("  "),
                          "  law: *i"]) + "\n"
    assert yaml.compose(document) is not None  # YAML, with aliases
    with Reader(bag) as reader, Writer(forged, version=9) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                                             offered_qos_profiles=c.ext.offered_qos_profiles)
                 for c in reader.connections}
        for c, stamp, raw in reader.messages():
            writer.write(conns[c.id], stamp, encode_string(document) if c.topic == "/run_parameters" else raw)
    capsys.readouterr()
    code = gyro_analyze([str(forged), "--out", str(tmp_path / "out")])
    line = one_line(capsys.readouterr().err, "gyro_analyze")
    assert code == 2 and "'run_parameters' message refused: line" in line and "a YAML alias (*" in line, line


def test_a_file_that_is_not_text_is_one_line(tmp_path, capsys):
    """Bytes that are not UTF-8 as a parameter file or as --rate-in: one line, exit 2 (was a UnicodeDecodeError)."""
    binary = tmp_path / "params.yaml"
    binary.write_bytes(bytes(range(128, 256)) * 8)
    assert gyro_simulate([str(ABC), str(binary)]) == 2
    assert "cannot read the parameter file: not UTF-8 text" in one_line(capsys.readouterr().err, "gyro_simulate")
    assert gyro_simulate([str(ABC), "--rate-in", str(binary), "--horizon", "1.0", "--quiet"]) == 2
    assert f"--rate-in {binary}: cannot read the rate file: not UTF-8 text" in one_line(capsys.readouterr().err,
                                                                                        "gyro_simulate")


def test_a_fifo_is_refused_not_waited_on(tmp_path, capsys):
    """A named pipe as a parameter file, or as a bag's storage file: one line at once (it blocked on open)."""
    fifo = tmp_path / "params.yaml"
    os.mkfifo(fifo)
    start = time.monotonic()
    assert gyro_simulate([str(ABC), str(fifo)]) == 2
    assert "is not a regular file" in one_line(capsys.readouterr().err, "gyro_simulate")
    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "0.05", "--bag", str(bag), "--quiet"]) == 0
    [mcap] = bag.glob("*.mcap")
    mcap.unlink()
    os.mkfifo(mcap)
    capsys.readouterr()
    assert gyro_analyze([str(bag), "--out", str(tmp_path / "out")]) == 2
    assert f"{mcap.name} is not a regular file" in one_line(capsys.readouterr().err, "gyro_analyze")
    assert time.monotonic() - start < 10.0


@pytest.mark.parametrize("case", ["its params file", "the bag's mcap", "the --bag", "in the --bag", "an earlier file"])
def test_rate_out_never_overwrites_an_input_or_a_file(tmp_path, capsys, case):
    """``--rate-out`` over the run's own params file or a bag's mcap replaced it (exit 0); into --bag: a traceback."""
    params = tmp_path / "short.yaml"
    params.write_text("/**:\n  ros__parameters:\n    horizon: 2.0\n")
    bag, earlier = tmp_path / "bag", tmp_path / "rate.csv"
    assert gyro_simulate([str(ABC), str(params), "--bag", str(bag), "--quiet"]) == 0
    earlier.write_text("mine\n")
    [mcap] = bag.glob("*.mcap")
    target, extra = {"its params file": (params, []), "the bag's mcap": (mcap, []),
                     "the --bag": (tmp_path / "new", ["--bag", str(tmp_path / "new")]),
                     "in the --bag": (tmp_path / "new" / "r.csv", ["--bag", str(tmp_path / "new")]),
                     "an earlier file": (earlier, [])}[case]
    before = {p: p.read_bytes() for p in (params, mcap, earlier)}
    capsys.readouterr()
    assert gyro_simulate([str(ABC), str(params), "--rate-out", str(target), *extra, "--quiet"]) == 2
    line = one_line(capsys.readouterr().err, "gyro_simulate")
    assert f"--rate-out {target}" in line, line
    assert {p: p.read_bytes() for p in before} == before and not (tmp_path / "new").exists()
    if case == "an earlier file":
        assert "--force replaces it" in line
        assert gyro_simulate([str(ABC), str(params), "--rate-out", str(target), "--force", "--quiet"]) == 0
        assert earlier.read_text().startswith("t_s,omega_hat_rad_s,variance_rad2_s2\n")


def test_a_write_error_on_rate_out_is_one_line_and_exit_1(capsys):
    """``--rate-out /dev/full``: a traceback; now one line, exit 1."""
    assert gyro_simulate([str(ABC), "--horizon", "200", "--rate-out", "/dev/full", "--quiet"]) == 1
    assert "cannot write --rate-out /dev/full: No space left on device" in one_line(capsys.readouterr().err,
                                                                                   "gyro_simulate")


@pytest.mark.parametrize("interval", ["nan", "inf", "1e300", "0", "-1e-3"])
def test_a_rate_interval_that_is_not_a_positive_part_of_the_run_is_refused(tmp_path, capsys, interval):
    code = gyro_simulate([str(ABC), "--rate-out", str(tmp_path / "r.csv"), f"--rate-interval={interval}"])
    line = one_line(capsys.readouterr().err, "gyro_simulate")
    assert code == 2 and f"--rate-interval {float(interval):g} s: allowed: > 0 and at most" in line, line
    assert not (tmp_path / "r.csv").exists()


def test_every_json_the_project_writes_is_json(tmp_path):
    """docs/datasheet.json held NaN (not JSON: strict parsers refuse it); non-finite numbers are null now."""
    import json

    from gyro_sim.tools.cli import json_text

    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not JSON")

    docs = Path(__file__).resolve().parents[1] / "docs"
    for path in sorted(docs.glob("*.json")):
        json.loads(path.read_text(), parse_constant=refuse)
    text = json_text({"a": float("nan"), "b": [float("inf"), 1.5], "c": {"d": -float("inf")}})
    assert json.loads(text, parse_constant=refuse) == {"a": None, "b": [None, 1.5], "c": {"d": None}}


def test_a_temperature_below_what_a_double_can_carry_is_refused_before_the_run(tmp_path, capsys):
    """noise.temperature: 1.0e-300 ran, then failed with a LinAlgError traceback (its PSD underflowed to 0)."""
    params = tmp_path / "cold.yaml"
    params.write_text("/**:\n  ros__parameters:\n    noise.temperature: 1.0e-300\n")
    assert gyro_simulate([str(ABC), str(params)]) == 2
    line = one_line(capsys.readouterr().err, "gyro_simulate")
    assert "'noise.temperature' = 1e-300 is out of range; allowed: 0 (off) or >= 1e-06" in line, line
    params.write_text("/**:\n  ros__parameters:\n    noise.temperature: 1.0e-6\n    horizon: 2.0\n")
    assert gyro_simulate([str(ABC), str(params), "--quiet"]) == 0
    assert "thermal ARW limit at 1e-06 K" in capsys.readouterr().out


@pytest.mark.parametrize(("name", "tiny", "smallest"), [
    ("readout.position_noise", "1.0e-300", "1e-18"),  # was a ZeroDivisionError traceback after 13 s
    ("drift.thermal_time", "1.0e-300", "1e-06"),
])
def test_an_electronics_value_below_what_it_can_mean_is_refused(tmp_path, capsys, name, tiny, smallest):
    """The electronics' parameters attacked (issue 36's last point): a value too small to be a number of the model."""
    params = tmp_path / "tiny.yaml"
    lines = ["/**:", "  ros__parameters:", "    estimator.method: kalman", "    readout.position_noise: 1.0e-14",
             "    drift.temperature_std: 1.0", f"    {name}: {tiny}", "    horizon: 2.0"]
    params.write_text("\n".join(lines) + "\n")
    assert gyro_simulate([str(ABC), str(params), "--quiet"]) == 2
    line = one_line(capsys.readouterr().err, "gyro_simulate")
    assert f"'{name}' = 1e-300 is out of range; allowed: 0 (off) or >= {smallest}" in line, line
    params.write_text(params.read_text().replace(tiny, smallest.replace("e-", ".0e-").replace("1e-06", "1.0e-6")))
    assert gyro_simulate([str(ABC), str(params), "--quiet"]) == 0, capsys.readouterr().err


def study_spec(tmp_path: Path, draw: str = "disturbance.seed: {integers: [0, 1000]}") -> Path:
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"base: [{ABC}]\nmembers: 2\nfixed: {{horizon: 1.0}}\ndraw:\n  {draw}\n")
    return spec


@pytest.mark.parametrize("bound", ["100000000000000000000000", "1e23"])
def test_an_integer_draw_beyond_64_bits_is_bad_input(tmp_path, capsys, bound):
    """``integers: [0, 10²³]`` failed inside the run (exit 1, "high is out of bounds for int64").

    (``1e23`` is a string in YAML 1.1: "takes two numbers".)
    """
    spec = study_spec(tmp_path, f"disturbance.seed: {{integers: [0, {bound}]}}")
    assert gyro_montecarlo([str(spec), "--out", str(tmp_path / "out"), "--workers", "1"]) == 2
    line = one_line(capsys.readouterr().err, "gyro_montecarlo")
    assert ("takes two numbers, got [0, '1e23']" if "e" in bound else "integers takes two 64-bit integers") in line
    assert not (tmp_path / "out").exists()


def test_workers_beyond_the_cores_are_refused(tmp_path, capsys):
    """``--workers 1000 --processes`` started 1,000 processes: out of memory, 222 tracebacks, Ctrl-C ignored."""
    from gyro_sim.montecarlo.run import default_workers

    code = gyro_montecarlo([str(study_spec(tmp_path)), "--out", str(tmp_path / "out"), "--workers", "1000",
                            "--processes"])
    line = one_line(capsys.readouterr().err, "gyro_montecarlo")
    assert code == 2 and f"--workers 1000: at most {default_workers()} here" in line, line


def test_a_scheduler_that_is_not_dask_is_one_line_within_seconds(tmp_path, capsys):
    """A server that accepts and never answers (an HTTP server waits for a request): it hung > 60 s."""
    import socket
    import threading

    from gyro_sim.montecarlo.run import CONNECT_TIMEOUT_S

    server = socket.create_server(("127.0.0.1", 0))
    accepted: list[socket.socket] = []
    thread = threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True)
    thread.start()
    start = time.monotonic()
    try:
        code = gyro_montecarlo([str(study_spec(tmp_path)), "--out", str(tmp_path / "out"), "--scheduler",
                                f"tcp://127.0.0.1:{server.getsockname()[1]}"])
    finally:
        server.close()
        for conn in accepted:
            conn.close()
    took = time.monotonic() - start
    lines = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert code == 1 and len(lines) == 1 and "sent no Dask handshake within" in lines[0], lines
    assert CONNECT_TIMEOUT_S <= took < CONNECT_TIMEOUT_S + 10.0, took


@pytest.mark.parametrize(("args", "message"), [
    (["--allan-seconds", "0"], "--allan-seconds 0: allowed: > 0 and <= 1000 s of physical time"),
    (["--quick", "--allan-seconds", "nan"], "--allan-seconds nan: allowed: > 0"),
    (["--temperature", "-5"], "--temperature -5: parameter 'noise.temperature' = -5.0 is out of range"),
    (["--drift-std", "inf"], "--drift-std inf: parameter 'drift.temperature_std' = inf is not finite"),
    (["--temperature", "1e300"], "--temperature 1e+300: parameter 'noise.temperature' = 1e+300 is out of range"),
    (["--allan-seconds", "1e300"], "--allan-seconds 1e+300: allowed: > 0 and <= 1000 s of physical time"),
])
def test_characterize_checks_its_options_before_the_first_experiment(tmp_path, capsys, args, message):
    """Each option is checked before any experiment runs.

    ``--allan-seconds 0`` failed after 193 s naming ``horizon``; ``--temperature`` was checked as late; with
    ``--quick``, ``--allan-seconds`` was ignored (now it is the quick run's length).
    """
    from gyro_sim.tools.characterize import main as gyro_characterize

    start = time.monotonic()
    assert gyro_characterize(["--out", str(tmp_path / "out"), *args]) == 2
    assert message in one_line(capsys.readouterr().err, "gyro_characterize")
    assert time.monotonic() - start < 5.0 and not (tmp_path / "out").exists()


@pytest.mark.parametrize("damage", ["garbage metadata.yaml", "mcap cut to 99 %"])
def test_a_bag_rosbags_cannot_read_is_recovered_from_its_storage_file(tmp_path, capsys, damage):
    """Read from the storage file, with one line saying why, as an unfinished bag is.

    Garbage metadata.yaml gave an 8-line error; a 99 %-cut mcap beside its metadata.yaml exit 2 and nothing
    read (without metadata.yaml it recovered).
    """
    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "10", "--bag", str(bag), "--quiet"]) == 0
    [mcap] = bag.glob("*.mcap")
    if damage == "garbage metadata.yaml":
        (bag / "metadata.yaml").write_text("{{{ garbage: [\n")
    else:
        os.truncate(mcap, mcap.stat().st_size * 99 // 100)
    capsys.readouterr()
    assert gyro_analyze([str(bag)]) == 0
    out, err = capsys.readouterr()
    [line] = [x for x in err.splitlines() if x.strip()]
    assert line.startswith(f"{bag} cannot be read as a whole (cannot read the bag: ") and "recovered" in line, err
    assert f"into {bag}.recovered" in line
    steps = int(out.split(" steps, ", 1)[0].rsplit(" ", 1)[1])
    if damage == "garbage metadata.yaml":
        assert steps == 10_000 and "incomplete chunk" not in line, (steps, line)
    else:
        assert 9_000 <= steps <= 10_000, steps


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_flipped_bit_in_a_bag_is_found(tmp_path, capsys, storage):
    """One mantissa bit of the final Ω̂ flipped in the storage file: exit 0, "complete", 475.67 → 350.67 rad/s.

    Now an mcap chunk's CRC-32 finds it (rosbags' reader and the recovery check it), and where that CRC is
    zeroed too, or in sqlite3, the bag's per-topic CRC-32 sums (metadata.yaml) say which topic was altered;
    gyro_analyze exits 1. The untouched bag is "verified"; a recovery of sqlite3 is "unverified".
    """
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    from gyro_sim.bag.reader import read_raw
    from gyro_sim.bag.writer import CHUNK_CRC_OFFSET

    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "5", "--bag", str(bag), "--storage", storage, "--quiet"]) == 0
    capsys.readouterr()
    assert gyro_analyze([str(bag)]) == 0
    assert "integrity: verified: 20008 messages on 6 topics match their CRC-32 sums" in capsys.readouterr().out
    last = read_raw(bag, ["estimates"])[0]["estimates"][-1]
    [store] = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    data = bytearray(store.read_bytes())
    assert data.count(last) == 1
    at = data.index(last) + len(last) - 3 * 8 + 5  # inside Ω̂_z, three doubles from the end of θ (Ω, d_x, d_y)
    data[at] ^= 0x10
    store.write_bytes(bytes(data))
    if storage == "mcap":
        assert gyro_analyze([str(bag)]) == 1
        assert one_line(capsys.readouterr().err, "gyro_analyze").endswith(
            f"{bag}: ALTERED: an mcap chunk's bytes fail the CRC-32 its recorder wrote")
        with store.open("rb") as f:
            chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
        assert all(c.uncompressed_crc != 0 for c in chunks) and len(chunks) >= 3, len(chunks)
        [(start, crc)] = [(i - len(c.compression) - 4 - 8 - 4 - CHUNK_CRC_OFFSET, c.uncompressed_crc) for c in chunks
                          if (i := data.index(c.data)) <= at < i + len(c.data)]
        field = slice(start + CHUNK_CRC_OFFSET, start + CHUNK_CRC_OFFSET + 4)
        assert data[start] == 0x06 and data[field] == crc.to_bytes(4, "little")
        data[field] = bytes(4)  # "not computed": the sums are left
        store.write_bytes(bytes(data))
    assert gyro_analyze([str(bag)]) == 1
    out, err = capsys.readouterr()
    assert "integrity: ALTERED: topic '/estimates' holds messages that differ from those written" in out, out
    assert "ALTERED" in one_line(err, "gyro_analyze")
    (bag / "metadata.yaml").unlink()
    assert gyro_analyze([str(bag)]) == 0
    assert "integrity: unverified: the bag carries no checksums" in capsys.readouterr().out


def test_the_recovery_of_an_altered_mcap_says_so(tmp_path, capsys):
    """A recorder killed, then a bit of a flushed chunk flipped: the recovery refuses it (exit 1), writes nothing."""
    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "5", "--bag", str(bag), "--quiet"]) == 0
    (bag / "metadata.yaml").unlink()  # as a SIGKILL leaves it: the chunks on disk, no metadata
    [store] = bag.glob("*.mcap")
    data = bytearray(store.read_bytes())
    data[len(data) // 3] ^= 0x01
    store.write_bytes(bytes(data))
    assert gyro_analyze([str(bag)]) == 1
    line = one_line(capsys.readouterr().err, "gyro_analyze")
    assert "ALTERED: an mcap chunk's bytes fail the CRC-32 its recorder wrote (the chunk after byte" in line, line
    assert not (tmp_path / "bag.recovered").exists()


def rewritten(bag: Path, out: Path, extra: list[tuple[str, bytes]]) -> Path:
    """A copy of ``bag`` (rosbags' Writer: no checksums) with ``extra`` (topic, message) appended at stamp 0."""
    from rosbags.rosbag2 import Reader, Writer

    with Reader(bag) as reader, Writer(out, version=9) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                                                offered_qos_profiles=c.ext.offered_qos_profiles)
                 for c in reader.connections}
        by_id = {c.id: conns[c.topic] for c in reader.connections}
        for c, stamp, raw in reader.messages():
            writer.write(by_id[c.id], stamp, raw)
        for topic, raw in extra:
            writer.write(conns[topic], 0, raw)
    return out


@pytest.mark.parametrize("group", ["player", "plant"])
def test_only_the_loops_own_nodes_give_the_runs_parameters(tmp_path, capsys, group):
    """A stranger's document with the run's id is listed as not used, not believed.

    One of group 'player' saying physical.omega_z = 99 made the analysis report a true rate of 99 rad/s (the
    run's: 10); a second document of group 'plant' is passed over the same way.
    """
    from gyro_sim.bag.connections import encode_string
    from gyro_sim.bag.reader import load_run, read_raw
    from gyro_sim.ros.topics import document_run, parse_run_parameters, run_parameters_text

    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "2", "--bag", str(bag), "--quiet"]) == 0
    run = document_run(parse_run_parameters(read_raw(bag, ["run_parameters"])[0]["run_parameters"][0]))
    forged = encode_string(run_parameters_text("/intruder", {"physical.omega_z": 99.0}, group, run))
    bad = rewritten(bag, tmp_path / "forged", [("/run_parameters", forged)])
    assert load_run(bad).cfg.plant.omega_z == load_run(bag).cfg.plant.omega_z
    capsys.readouterr()
    assert gyro_analyze([str(bad)]) == 0
    out = capsys.readouterr().out
    why = ("group 'player': not a node of the loop" if group == "player" else
           "a second document of group 'plant'; ")
    assert "run_parameters not used (only the loop's nodes give the run's parameters): " in out, out
    assert f"/intruder ({why}" in out and "true 10 rad/s" in out, out


def test_a_forged_document_under_a_nodes_own_name_is_not_copied(tmp_path, capsys):
    """A second 'plant' document under the plant's own node name, saying physical.omega_z = 99.

    The analysis passed it over, but ``RecordedRun.parameters`` (keyed by node name, the later document
    won) gave it to ``--reestimate``'s parameter file: a file that re-ran the loop at 99 rad/s. Now it,
    and ``gyro_replay --params-out`` (which wrote ``{}`` for any gyro_simulate bag: its nodes are not
    named plant_node …), hold the plant's first document: 10 rad/s, in a ``plant_node`` block.
    """
    from gyro_sim.bag.connections import encode_string
    from gyro_sim.bag.reader import load_run, read_raw
    from gyro_sim.core.parameters import read_parameter_file
    from gyro_sim.ros.topics import document_run, parse_run_parameters, run_parameters_text
    from gyro_sim.tools.replay import main as gyro_replay

    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "2", "--bag", str(bag), "--quiet"]) == 0
    docs = [parse_run_parameters(r) for r in read_raw(bag, ["run_parameters"])[0]["run_parameters"]]
    [plant] = [d for d in docs if d["parameters"].get("physical.omega_z") is not None and "plant" in d["node"]]
    forged = encode_string(run_parameters_text(plant["node"], {**plant["parameters"], "physical.omega_z": 99.0},
                                               "plant", document_run(plant)))
    bad = rewritten(bag, tmp_path / "forged", [("/run_parameters", forged)])
    assert load_run(bad).parameters[plant["node"]]["physical.omega_z"] == 10.0
    out = tmp_path / "params.yaml"
    assert gyro_replay([str(bad), "--params-out", str(out)]) == 0
    capsys.readouterr()
    blocks = read_parameter_file(out)
    assert set(blocks) == {"plant_node", "controller_node", "estimator_node"}
    assert blocks["plant_node"]["physical.omega_z"] == 10.0


@pytest.mark.parametrize("case", ["-p physical.omega_z", "-p recorder.path", "--out the source",
                                  "--params-out over a file", "--params-out in the bag"])
def test_replay_refuses_what_would_be_ignored_or_overwritten(tmp_path, capsys, case):
    """One line and exit 2 for each, before anything is written.

    Re-estimation ``-p physical.omega_z=99.0`` (recorded as if applied) or ``-p recorder.path=SRC`` were passed
    over without a word; ``--out SRC --force`` wrote a bag, a png and a yaml into the source bag.
    """
    from gyro_sim.tools.replay import main as gyro_replay

    bag = tmp_path / "bag"
    assert gyro_simulate([str(ABC), "--horizon", "2", "--bag", str(bag), "--quiet"]) == 0
    (tmp_path / "mine.yaml").write_text("mine\n")
    before = sorted((p.name, p.read_bytes()) for p in bag.iterdir())
    args, said = {
        "-p physical.omega_z": (["--reestimate", "--out", str(tmp_path / "out"), "-p", "physical.omega_z=99.0"],
                                "-p physical.omega_z: a parameter of every node of the loop (shared)"),
        "-p recorder.path": (["--reestimate", "--out", str(tmp_path / "out"), "-p", f"recorder.path={bag}"],
                             "-p recorder.path: a parameter of the recorder node"),
        "--out the source": (["--reestimate", "--out", str(bag), "--force"], f"--out {bag} is where the source bag"),
        "--params-out over a file": (["--params-out", str(tmp_path / "mine.yaml")], "exists; --force replaces it"),
        "--params-out in the bag": (["--params-out", str(bag / "p.yaml")], "lies in the run's bag"),
    }[case]
    capsys.readouterr()
    assert gyro_replay([str(bag), *args]) == 2
    assert said in one_line(capsys.readouterr().err, "gyro_replay")
    assert sorted((p.name, p.read_bytes()) for p in bag.iterdir()) == before
    assert (tmp_path / "mine.yaml").read_text() == "mine\n" and not (tmp_path / "out").exists()


def test_a_very_long_run_says_so_at_its_start_and_ends_at_ctrl_c(tmp_path):
    """A 10¹²-step horizon (dt 1e-6) started with no word and a first ETA of 298,117 s after 5 s."""
    import signal
    import subprocess
    import sys

    params = tmp_path / "long.yaml"
    params.write_text("/**:\n  ros__parameters:\n    dt: 1.0e-6\n    horizon: 1.0e+6\n")
    proc = subprocess.Popen([sys.executable, "-P", "-m", "gyro_sim.tools.simulate", str(ABC), str(params)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert first.startswith("gyro_simulate: 1,000,000,000,000 steps (1000 s of physical time, dt = 1e-06): a long "
                            "run; a progress line with its ETA every 5 s"), first
    assert proc.returncode == 130 and "interrupted at step" in err and "Traceback" not in err, err


def test_a_bag_of_a_diverged_run_is_said_to_be_one(tmp_path, capsys):
    """A bag whose state turns NaN (gyro_simulate wrote one, for ftr.amplitude 1e300): gyro_analyze exited 0."""
    from dataclasses import replace

    import numpy as np

    from gyro_sim.bag.simulated import write_bag
    from gyro_sim.loop.config import LoopConfig
    from gyro_sim.loop.simulate import simulate

    cfg = LoopConfig.from_files(ABC, overrides={"horizon": 1.0})
    traj = simulate(cfg)
    state = traj.state.copy()
    state[600:] = np.nan
    write_bag(tmp_path / "bag", cfg, replace(traj, state=state))
    assert gyro_analyze([str(tmp_path / "bag")]) == 1
    line = one_line(capsys.readouterr().err, "gyro_analyze")
    assert "DIVERGED: the state or the estimates are not finite from step 600 on" in line, line


@pytest.mark.parametrize("overlay", [
    [CONFIG / "ftr.yaml", "ftr.amplitude: 1.0e+300"],
    [CONFIG / "ftr.yaml", "ftr.pll_bandwidth: 1.0e+300"],
    ["drift.temperature_std: 1.0", "drift.coefficients: [1.0e+300, 0.0, 0.0]"],
    ["adaptation.gamma_d: 1.0e+9", "adaptation.gamma_k: 1.0e+9", "adaptation.gamma_omega: 1.0e+9"],
], ids=["ftr.amplitude", "ftr.pll_bandwidth", "drift.coefficients", "gamma"])
def test_a_run_that_blows_up_ends_with_exit_1_not_nan_metrics(tmp_path, capsys, overlay):
    """Each printed NaN states and metrics ("settling 0.002") and exited 0, where the graph stops with exit 1."""
    files = [str(p) for p in overlay if isinstance(p, Path)]
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    horizon: 200.0\n"
                      + "".join(f"    {line}\n" for line in overlay if isinstance(line, str)))
    assert gyro_simulate([str(ABC), *files, str(params), "--quiet"]) == 1
    out, err = capsys.readouterr()
    line = one_line(err, "gyro_simulate")
    assert " diverged at step " in line and "nan" not in out.lower(), (line, out)


def test_an_integer_parameter_beyond_64_bits_is_refused(tmp_path, capsys):
    """A ROS integer parameter is an int64: ``disturbance.seed: 10²³`` ran in gyro_simulate (exit 0)."""
    params = tmp_path / "seed.yaml"
    params.write_text("/**:\n  ros__parameters:\n    disturbance.seed: 100000000000000000000000\n")
    assert gyro_simulate([str(ABC), str(params), "--quiet"]) == 2
    line = one_line(capsys.readouterr().err, "gyro_simulate")
    assert "'disturbance.seed' = 100000000000000000000000 is not a 64-bit integer" in line, line


FULL_DISK = """
import sys
from gyro_sim.tools.analyze import main as gyro_analyze
from gyro_sim.tools.simulate import main as gyro_simulate
bag = sys.argv[1] + "/bag"
print("simulate", gyro_simulate([sys.argv[2], "--horizon", "20", "--bag", bag, "--quiet"]), flush=True)
print("analyze", gyro_analyze([bag]), flush=True)
"""


def test_a_full_disk_stops_the_bag_in_one_line_and_its_analysis_recovers_elsewhere(tmp_path):
    """Disk full: gyro_analyze in place exited 1 with ENOSPC; gyro_simulate's bag gave a traceback.

    A real full filesystem: a 3 MiB tmpfs mounted in a private mount namespace (``unshare -rm``, no root
    needed where user namespaces are allowed), the bag written there (~6 MB wanted).
    """
    import shutil
    import subprocess
    import sys

    assert shutil.which("unshare"), "this test needs util-linux's unshare (a private tmpfs to fill)"
    disk, elsewhere = tmp_path / "disk", tmp_path / "tmp"
    disk.mkdir()
    elsewhere.mkdir()
    script = 'mount -t tmpfs -o size=3m tmpfs "$1" && exec "$2" -P -c "$3" "$1" "$4"'
    proc = subprocess.run(["unshare", "-rm", "sh", "-c", script, "sh", str(disk), sys.executable, FULL_DISK, str(ABC)],
                          capture_output=True, text=True, timeout=300, env={**os.environ, "TMPDIR": str(elsewhere)})
    assert "mount:" not in proc.stderr and "unshare:" not in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "simulate 1" in proc.stdout and "analyze 0" in proc.stdout, (proc.stdout[-2000:], proc.stderr)
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert lines[0] == (f"gyro_simulate: error: cannot write --bag {disk}/bag: No space left on device (what was "
                        f"written is unfinished: `gyro_analyze {disk}/bag` recovers it)"), lines
    [recovery] = elsewhere.glob("gyro_analyze-*/bag.recovered")
    assert lines[1].startswith(f"{disk}/bag was not finished by its recorder: recovered ")
    assert lines[1].endswith(f"into {recovery}; the last {lines[1].split('the last ')[1].split()[0]} bytes were an "
                             "incomplete chunk (no room beside the bag: No space left on device; it stays there, "
                             "remove it when done)"), lines[1]
    steps = int(proc.stdout.split("law 'abc', ", 1)[1].split(" steps", 1)[0])
    assert 1_000 < steps < 20_000 and "INCOMPLETE (the run was stopped)" in proc.stdout, steps
