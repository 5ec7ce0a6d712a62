"""One error path per command (issue 14): broken bags, unwritable outputs, bad options and
signals each give one line on stderr, ``fmvnet CMD: error: ...`` (or ``interrupted``), the
exit status a shell expects, and no half-written output."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.data.bags import (
    DEFAULT_EPOCH_S,
    TOPIC_NAME_RULE,
    BagError,
    read_clouds,
    stamp_to_ns,
    topic_name_problem,
    write_scan_bag,
)
from fmvnet_core.errors import OutputError
from fmvnet_core.support import outputs
from fmvnet_core.support.images import write_png
from fmvnet_core.support.interrupts import uninterrupted
from fmvnet_ros import cli
from fmvnet_ros.cli import main as fmvnet

from bag_helpers import tiny_scan_bag

REPO = Path(__file__).resolve().parent.parent
DAMAGED = "it is damaged or incomplete: copy or record it again"
CHOOSE = "choose a path in a folder you can write"
NOT_A_FOLDER = f"Not a directory; a part of the path is a file, not a folder; {CHOOSE}"
IN_PROC = f"No such file or directory; nothing new can be made there (as in /proc); {CHOOSE}"


def _err(capsys) -> str:
    return capsys.readouterr().err


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory) -> Path:
    return tiny_scan_bag(tmp_path_factory.mktemp("good") / "bag")


def _cut_in_half(bag: Path) -> str:
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    return "File end magic is invalid"


def _garbage_metadata(bag: Path) -> str:
    (bag / "metadata.yaml").write_text("{{{ not: yaml ::: [")
    return f"Could not load YAML from {bag}/metadata.yaml: while parsing a flow mapping"


def _mcap_deleted(bag: Path) -> str:
    next(bag.glob("*.mcap")).unlink()
    return f"Some database files are missing: ['{bag}/bag.mcap']"


@pytest.mark.parametrize("command", ["replay", "eval"])
@pytest.mark.parametrize("damage", [_cut_in_half, _garbage_metadata, _mcap_deleted])
def test_a_broken_bag_is_one_line(command, damage, tmp_path, capsys):
    bag = tiny_scan_bag(tmp_path / "bag")
    reason = damage(bag)
    extra = ["--out", str(tmp_path / "labelled")] if command == "replay" else []
    assert fmvnet([command, str(bag), *extra]) == 1
    assert _err(capsys) == f"fmvnet {command}: error: {bag}: cannot read the bag: {reason}; {DAMAGED}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no labelled bag, no .partial


def _under_a_file(tmp_path: Path) -> tuple[Path, str]:
    (tmp_path / "file").write_text("a regular file")
    return tmp_path / "file" / "out", NOT_A_FOLDER


def _under_proc(_tmp_path: Path) -> tuple[Path, str]:
    return Path("/proc/out"), IN_PROC  # fails for root too


@pytest.mark.parametrize("place", [_under_a_file, _under_proc])
def test_replay_output_that_cannot_be_written(good_bag, place, tmp_path, capsys):
    out, reason = place(tmp_path)
    assert fmvnet(["replay", str(good_bag), "--out", str(out)]) == 1
    assert _err(capsys) == f"fmvnet replay: error: cannot write the bag {out}: {reason}\n"


@pytest.mark.parametrize("place", [_under_a_file, _under_proc])
def test_kitti2bag_output_that_cannot_be_written(kitti_sequence, place, tmp_path, capsys):
    out, reason = place(tmp_path)
    assert fmvnet(["kitti2bag", str(kitti_sequence), str(out), "--scans", "0-0"]) == 1
    assert _err(capsys) == f"fmvnet kitti2bag: error: cannot write the bag {out}: {reason}\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder, whatever its mode")
def test_kitti2bag_into_a_folder_the_user_cannot_write(kitti_sequence, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    try:
        assert fmvnet(["kitti2bag", str(kitti_sequence), str(locked / "bag"), "--scans", "0-0"]) == 1
    finally:
        locked.chmod(0o700)
    assert _err(capsys) == (f"fmvnet kitti2bag: error: cannot write the bag {locked / 'bag'}: Permission denied; "
                            f"no permission to write there; {CHOOSE}\n")


def test_viz_output_folder_that_is_a_file(kitti_sequence, tmp_path, capsys):
    scan = kitti_sequence / "velodyne" / "000000.bin"
    file = tmp_path / "file"
    file.write_text("a regular file")
    assert fmvnet(["viz", str(scan), "--out", str(file)]) == 1
    assert _err(capsys) == (f"fmvnet viz: error: cannot write the --out folder {file}: File exists; "
                            f"a file of that name is in the way; {CHOOSE}\n")
    assert fmvnet(["viz", str(scan), "--out", str(tmp_path / "pngs"), "--row-scale", "0"]) == 2  # a usage error
    assert _err(capsys) == "fmvnet viz: error: --row-scale must be >= 1, got 0\n"
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_a_file_appears_whole_or_not_at_all(tmp_path):
    rgb = np.zeros((2, 3, 3), np.uint8)
    assert write_png(tmp_path / "a.png", rgb).read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]  # the staged .a.png.partial is gone
    with pytest.raises(OutputError, match=f"cannot write PNG /proc/a.png: .*; {CHOOSE}$"):
        write_png("/proc/a.png", rgb)
    with pytest.raises(OutputError, match="cannot write file .*: Is a directory"):
        outputs.write_bytes(tmp_path, b"x")
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]


def test_kitti2bag_refuses_an_invalid_topic_name(kitti_sequence, tmp_path, capsys):
    assert fmvnet(["kitti2bag", str(kitti_sequence), str(tmp_path / "bag"), "--topic", "bad topic!"]) == 1
    assert _err(capsys) == (
        "fmvnet kitti2bag: error: --topic 'bad topic!' is not a valid topic name: it contains ' ', '!', "
        f"it does not start with '/' (a bag records fully qualified names); {TOPIC_NAME_RULE}\n"
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["/velodyne_points", "/a/b_2/C", "/_x"])
def test_valid_topic_names(name):
    assert topic_name_problem(name) is None


@pytest.mark.parametrize("name, problem", [
    ("", "it is empty"),
    ("points", "it does not start with '/' (a bag records fully qualified names)"),
    ("/", "it ends with '/'"),
    ("/points/", "it ends with '/'"),
    ("/a//b", "it contains '//'"),
    ("/a/1b", "a token starts with a digit"),
    ("/2d", "a token starts with a digit"),
    ("~/points", "it contains '~', it does not start with '/' (a bag records fully qualified names)"),
    ("/{node}/points", "it contains '{', '}'"),
    ("/lidar-top", "it contains '-'"),
    ("/" + "a" * 247, "it has 248 characters, more than 247"),
])
def test_invalid_topic_names(name, problem):
    assert topic_name_problem(name) == f"{problem}; {TOPIC_NAME_RULE}"


def test_kitti2bag_without_times_says_how_it_stamps(kitti_sequence, tmp_path, capsys):
    sequence = tmp_path / "00"
    (sequence / "velodyne").mkdir(parents=True)
    for scan in ("000000.bin", "000001.bin"):
        (sequence / "velodyne" / scan).symlink_to(kitti_sequence / "velodyne" / scan)
    out = tmp_path / "bag"
    sensor = dataset_config("semantickitti").sensor
    assert fmvnet(["kitti2bag", str(sequence), str(out)]) == 0
    assert _err(capsys).splitlines()[0] == (
        f"fmvnet kitti2bag: {sequence} has no times.txt: stamping scan N at N x {sensor.scan_period_s:g} s "
        f"(the {sensor.name} scan period) + --time-offset"
    )
    expected = [stamp_to_ns(DEFAULT_EPOCH_S + n * sensor.scan_period_s) for n in (0, 1)]
    assert [c.stamp_ns for c in read_clouds(out)] == expected


def _start_kitti2bag(source: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fmvnet_ros.cli", "kitti2bag", str(source), str(out)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_write_leaves_nothing(kitti_sequence, tmp_path, signum):
    out = tmp_path / "bag"
    storage = out.with_name("bag.partial") / "bag" / "bag.mcap"
    process = _start_kitti2bag(kitti_sequence, out)
    deadline = time.monotonic() + 60
    while not (storage.is_file() and storage.stat().st_size) and process.poll() is None:
        assert time.monotonic() < deadline, "kitti2bag never started writing"
        time.sleep(0.005)
    assert process.poll() is None, f"kitti2bag ended before the signal: {process.communicate()}"
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signum
    assert stderr == f"fmvnet kitti2bag: interrupted ({signal.Signals(signum).name})\n"
    assert stdout == ""
    assert list(tmp_path.iterdir()) == []  # neither bag/ nor bag.partial/


def test_a_killed_writer_is_cleaned_up_by_the_next(kitti_sequence, tmp_path, capsys):
    """SIGKILL cannot be caught; the next write of the same bag removes what it left."""
    leftover = tmp_path / "bag.partial" / "bag"
    leftover.mkdir(parents=True)
    (leftover / "bag.mcap").write_bytes(b"half")
    assert fmvnet(["kitti2bag", str(kitti_sequence), str(tmp_path / "bag"), "--scans", "0-0"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    assert len(list(read_clouds(tmp_path / "bag"))) == 1


def _command_module(monkeypatch, run) -> None:
    """A subcommand ``fmvnet probe`` whose ``run`` is ``run``, for the error path itself."""
    module = types.ModuleType("probe_command")
    module.add_arguments = lambda parser: None  # type: ignore[attr-defined]
    module.run = lambda args: run()  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "probe_command", module)
    monkeypatch.setitem(cli.COMMANDS, "probe", ("probe_command", "probe"))


def test_unexpected_errors_keep_their_traceback(monkeypatch):
    def bug():
        raise RuntimeError("a bug")

    _command_module(monkeypatch, bug)
    with pytest.raises(RuntimeError, match="a bug"):
        fmvnet(["probe"])

    def socket_trouble():
        raise OSError("no file named")  # an OSError about no file is not an expected one

    _command_module(monkeypatch, socket_trouble)
    with pytest.raises(OSError, match="no file named"):
        fmvnet(["probe"])


def test_an_os_error_about_a_file_is_one_line(monkeypatch, tmp_path, capsys):
    _command_module(monkeypatch, lambda: open(tmp_path / "missing.txt").read())
    assert fmvnet(["probe"]) == 1
    assert _err(capsys) == (f"fmvnet probe: error: {tmp_path / 'missing.txt'}: No such file or directory; "
                            "check the path and its permissions\n")


def test_a_signal_waits_for_an_uninterrupted_step(monkeypatch, capsys):
    steps = []

    def work():
        with uninterrupted():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler would have run here
            steps.append("finished")
        steps.append("after")  # never: the held signal is raised as the block ends

    _command_module(monkeypatch, work)
    before = signal.getsignal(signal.SIGTERM)
    assert fmvnet(["probe"]) == 143
    assert steps == ["finished"]
    assert _err(capsys) == "fmvnet probe: interrupted (SIGTERM)\n"
    assert signal.getsignal(signal.SIGTERM) == before  # the command's handler is gone


def test_the_bag_writer_refuses_an_invalid_topic_before_writing(tmp_path):
    with pytest.raises(BagError, match=r"^topic 'points': it does not start with '/'"):
        write_scan_bag(tmp_path / "bag", [], topic="points")
    assert list(tmp_path.iterdir()) == []
