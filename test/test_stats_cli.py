"""``fmvnet stats`` on the real scans of sequence 00: the promised JSON names and Table V's ordering."""

from __future__ import annotations

import json

from fmvnet_ros.cli import main


def test_stats_json_names_values_and_ordering(kitti_sequence, capsys):
    assert main(["stats", str(kitti_sequence), "--widths", "512,2048", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"settings", "scans"}
    assert set(result["settings"]) == {"sp_dsk", "sp_sk", "su_dsk", "su_sk"}
    for per_width in result["settings"].values():
        assert set(per_width) == {"512", "2048"}
        for cell in per_width.values():
            assert set(cell) == {"k_ratio", "upper_bound_miou", "upper_bound_miou_all_classes"}
            assert 0 < cell["k_ratio"] <= 100 and 0 < cell["upper_bound_miou"] <= 100
            assert cell["upper_bound_miou_all_classes"] <= cell["upper_bound_miou"]
    assert [s["scan"] for s in result["scans"]] == [f"{i:06d}" for i in range(6)]
    for scan in result["scans"]:
        assert set(scan) == {"scan", "num_points", "num_rings", "max_ring_points", "labelled"}
        assert scan["num_rings"] == 64 and 2000 < scan["max_ring_points"] <= 2180
        assert 100_000 < scan["num_points"] < 150_000
    assert [s["labelled"] for s in result["scans"]] == [True] * 3 + [False] * 3

    settings = result["settings"]
    for width in ("512", "2048"):
        for metric in ("k_ratio", "upper_bound_miou"):
            # SU++ above SP, skewed at least as high as deskewed (Table V)
            assert settings["su_dsk"][width][metric] > settings["sp_dsk"][width][metric]
            assert settings["su_sk"][width][metric] > settings["sp_sk"][width][metric]
            assert settings["su_sk"][width][metric] >= settings["su_dsk"][width][metric]
    # the paper's 64x2048 gap: SU++ keeps ~10 points in 100 more than SP
    assert settings["su_dsk"]["2048"]["k_ratio"] - settings["sp_dsk"]["2048"]["k_ratio"] > 8


def test_stats_table_and_errors(kitti_sequence, capsys):
    assert main(["stats", str(kitti_sequence), "--scans", "3-5", "--widths", "512"]) == 0
    out = capsys.readouterr().out
    assert "SU+++SK" in out and "64x512" in out and "000005" in out
    assert main(["stats", str(kitti_sequence), "--widths", "wide"]) == 1
    assert "--widths 'wide'" in capsys.readouterr().err
    assert main(["stats", str(kitti_sequence / "velodyne")]) == 1
    assert "not a KITTI sequence folder" in capsys.readouterr().err


def test_stats_scan_range_outside_the_sequence(kitti_sequence, capsys):
    assert main(["stats", str(kitti_sequence), "--scans", "7-9"]) == 1
    assert "no scans in that range" in capsys.readouterr().err
