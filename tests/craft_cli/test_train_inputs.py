"""craft train's bad settings are one-line errors before any data is read."""

from __future__ import annotations

from tests.conftest import craft_inprocess


def test_a_negative_shift_is_refused(tmp_path, capsys):
    code, _, err = craft_inprocess(capsys, "train", tmp_path / "mix", "--out", tmp_path / "run",
                                   "--policy", "state", "--shift-m", "-0.1")
    assert code == 2, err
    assert err.count("\n") == 1, err
    assert "shift_m" in err
    assert not (tmp_path / "run").exists()


def test_a_yaw_range_past_half_a_turn_is_refused(tmp_path, capsys):
    code, _, err = craft_inprocess(capsys, "train", tmp_path / "mix", "--out", tmp_path / "run",
                                   "--policy", "state", "--yaw-deg", "200")
    assert code == 2, err
    assert err.strip() == "craft train: error: yaw_deg must be in [0, 180], got 200.0"
    assert not (tmp_path / "run").exists()
