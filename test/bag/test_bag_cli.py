"""``mixed-coord bag``: output, JSON, exit codes and the one-line errors for bad bags."""

import json

import numpy as np
import pytest

from mixed_coord.bag.convert import bag_to_result
from mixed_coord.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_info_table_and_json(capsys, short_run, short_bag):
    sc, orig = short_run
    code, out, err = run_cli(capsys, "bag", "info", str(short_bag))
    assert code == 0 and err == ""
    assert "finished" in out and "scenario:  paper" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("/robot_2/odom "))
    assert line.split()[1:3] == ["nav_msgs/msg/Odometry", "301"]
    code, out, _ = run_cli(capsys, "bag", "info", str(short_bag), "--json")
    info = json.loads(out)
    assert code == 0 and info["finished"] and info["message_count"] == sum(t["count"] for t in info["topics"])
    # scenario, clock and metrics, 4 robots' 6 topics, /tf at every sample, /markers at 0, 10, ..., 300
    assert info["message_count"] == 1 + 2 * 301 + 4 * (3 * 301 + 3 * 300) + 301 + 31
    assert info["custom_data"]["mixed_coord.engine"] == "reference"


@pytest.mark.parametrize("action", ["info", "analyze", "replay"])
def test_missing_bag_is_one_line_and_exit_2(capsys, tmp_path, action):
    code, out, err = run_cli(capsys, "bag", action, str(tmp_path / "nope"))
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        f"mixed-coord: error: BAG: invalid value '{tmp_path / 'nope'}'; "
        "no such bag (neither a rosbag2 folder nor an .mcap file)"
    ]


def test_unreadable_bag_exit_2(capsys, tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "b_0.mcap").write_bytes(b"garbage!" * 4)
    code, _, err = run_cli(capsys, "bag", "info", str(tmp_path / "b"))
    assert code == 2 and "not an MCAP file" in err and "Traceback" not in err


def test_analyze_json_matches_the_library(capsys, short_run, short_bag):
    from mixed_coord.core.metrics import summarize

    sc, orig = short_run
    code, out, _ = run_cli(capsys, "bag", "analyze", str(short_bag), "--json")
    report = json.loads(out)
    assert code == 0
    assert report["p_form"] == pytest.approx(summarize(orig)["p_form"], rel=1e-12)
    assert report["gaps"] == {} and report["recorded"]["samples"] == 301
    code, out, _ = run_cli(capsys, "bag", "analyze", str(short_bag))
    assert code == 0 and "recorded on /formation/metrics" in out and "settle r2@120" in out


def test_export_writes_the_bag_of_a_saved_result(capsys, short_run, tmp_path):
    sc, orig = short_run
    orig.save(tmp_path / "result.npz")
    code, out, err = run_cli(capsys, "bag", "export", str(tmp_path / "result.npz"), "--out", str(tmp_path / "bag"))
    assert code == 0 and out.startswith(f"wrote {tmp_path / 'bag'}: 8147 messages on 29 topics"), out + err
    back = bag_to_result(tmp_path / "bag")
    assert np.array_equal(back.e, orig.e) and np.array_equal(back.q[..., :2], orig.q[..., :2])
    code, _, err = run_cli(capsys, "bag", "export", str(tmp_path / "result.npz"), "--out", str(tmp_path / "bag"))
    assert code == 2 and "never overwritten" in err
    code, _, err = run_cli(capsys, "bag", "export", str(tmp_path / "nothing.npz"), "--out", str(tmp_path / "b2"))
    assert code == 2 and "not a mixed_coord Result file" in err
    assert not (tmp_path / "b2").exists()


def test_replay_options_are_checked_before_ros_starts(capsys, short_bag):
    with pytest.raises(SystemExit) as exc:
        main(["bag", "replay", str(short_bag), "--rate", "0"])
    assert exc.value.code == 2 and "speed factor > 0" in capsys.readouterr().err
    code, _, err = run_cli(capsys, "bag", "replay", str(short_bag), "--topics", "/robot_9/odom")
    assert code == 2 and "--topics: invalid value ['/robot_9/odom']; not in the bag" in err
