"""Mixture selection math: counts, repeats floor(N2/N1), p_srp, seeds, per task."""

from __future__ import annotations

import pytest

from craft_ros.mixing.mix import (
    Candidate,
    MixError,
    RepeatPolicy,
    p_srp,
    p_srp_warning,
    repeat_factor,
    segment_repeats,
    select_episodes,
    stage_composition,
)
from craft_ros.types import EpisodeKind, Stage

FULL_STAGES = (Stage.SRP, Stage.PIP, Stage.SRP)


def pool(kind: EpisodeKind, per_target: dict[str, int]) -> list[Candidate]:
    return [Candidate(f"/bags/{kind.value}/{t}_{i}", f"{kind.value}_{t}_{i}", kind, t)
            for t, n in per_target.items() for i in range(n)]


FULL = pool(EpisodeKind.FULL, {"red_cube": 6, "blue_block": 4})
SRP = pool(EpisodeKind.SRP, {"red_cube": 20, "blue_block": 15, "green_cylinder": 5})


def test_counts_and_no_duplicates():
    sel = select_episodes(FULL, SRP, 5, 17, seed=0)
    assert len(sel.full) == 5
    assert len(sel.srp) == 17
    assert len(set(sel.full)) == 5
    assert len(set(sel.srp)) == 17
    assert set(sel.full) <= set(FULL)
    assert set(sel.srp) <= set(SRP)
    assert sel.tasks == ()


def test_same_seed_same_mixture_regardless_of_input_order():
    a = select_episodes(FULL, SRP, 4, 10, seed=7)
    b = select_episodes(list(reversed(FULL)), list(reversed(SRP)), 4, 10, seed=7)
    assert a == b
    others = {select_episodes(FULL, SRP, 4, 10, seed=s) for s in range(1, 6)}
    assert any(o != a for o in others)


def test_per_task_draws_n1_and_n2_of_each_task_with_full_episodes():
    sel = select_episodes(FULL, SRP, 3, 10, seed=1, per_task=True)
    assert sel.tasks == ("blue_block", "red_cube")  # green_cylinder has no full episodes
    for task in sel.tasks:
        assert sum(c.target == task for c in sel.full) == 3
        assert sum(c.target == task for c in sel.srp) == 10
    assert not any(c.target == "green_cylinder" for c in sel.srp)
    assert sel == select_episodes(FULL, SRP, 3, 10, seed=1, per_task=True)



def test_the_full_stage_draw_is_the_same_with_and_without_srp_and_nested_over_n1():
    """Arms of a study differ only in what they are meant to: w/o and w/ SRP at one N1 train on
    the same full-stage episodes, and a smaller N1 is a subset of a larger one."""
    for per_task in (False, True):
        wo = select_episodes(FULL, SRP, 3, 0, seed=4, per_task=per_task)
        w = select_episodes(FULL, SRP, 3, 9, seed=4, per_task=per_task)
        assert wo.full == w.full
        big = select_episodes(FULL, SRP, 4, 12, seed=4, per_task=per_task)
        assert set(wo.full) <= set(big.full)
        assert set(w.srp) <= set(big.srp)


def test_srp_tasks_choose_who_gets_n2_srp_episodes_with_or_without_full_ones():
    """The novel-target arm: full-stage episodes of the tasks, SRP episodes of one object that
    has none."""
    sel = select_episodes(FULL, SRP, 2, 5, seed=0, per_task=True,
                          srp_tasks=("green_cylinder",))
    assert sel.tasks == ("blue_block", "green_cylinder", "red_cube")
    assert {c.target for c in sel.srp} == {"green_cylinder"}
    assert len(sel.srp) == 5
    assert not any(c.target == "green_cylinder" for c in sel.full)
    both = select_episodes(FULL, SRP, 2, 5, seed=0, per_task=True,
                           srp_tasks=("red_cube", "green_cylinder"))
    assert sum(c.target == "red_cube" for c in both.srp) == 5
    with pytest.raises(MixError, match="task green_cylinder: 0/2 full-stage, 5/6 SRP"):
        select_episodes(FULL, SRP, 2, 6, seed=0, per_task=True,
                        srp_tasks=("green_cylinder",))


@pytest.mark.parametrize(("n1", "n2", "factor", "ratio"), [
    (100, 200, 2, 2 / 3), (100, 0, 1, 0.0), (3, 10, 3, 10 / 13), (50, 49, 1, 49 / 99),
    (10, 40, 4, 0.8),
])
def test_repeat_factor_is_floor_n2_over_n1_and_p_srp(n1, n2, factor, ratio):
    assert repeat_factor(n1, n2) == factor
    assert p_srp(n1, n2) == pytest.approx(ratio)


def test_p_srp_warning_above_0_8():
    assert p_srp_warning(10, 40) is None
    warning = p_srp_warning(10, 41)
    assert warning is not None
    assert "0.804 > 0.8" in warning


def test_segment_repeats_per_policy():
    assert segment_repeats(FULL_STAGES, EpisodeKind.FULL, RepeatPolicy.AUTO, 3) == (1, 3, 1)
    assert segment_repeats(FULL_STAGES, EpisodeKind.FULL, RepeatPolicy.FULL, 3) == (3, 3, 3)
    assert segment_repeats(FULL_STAGES, EpisodeKind.FULL, RepeatPolicy.NONE, 3) == (1, 1, 1)
    for policy in RepeatPolicy:
        assert segment_repeats((Stage.SRP,), EpisodeKind.SRP, policy, 3) == (1,)


def test_stage_composition_orders_stages_and_counts_by_kind():
    seg = {"frame_start": 0, "start_ns": 0, "end_ns": 1}
    manifest = {
        "totals": {"PIP": {"episodes": 1, "segments": 1, "segments_repeated": 2, "frames": 10,
                           "frames_repeated": 20},
                   "SRP": {"episodes": 2, "segments": 3, "segments_repeated": 3, "frames": 30,
                           "frames_repeated": 30}},
        "episodes": [
            {"kind": "full", "segments": [{**seg, "stage": "SRP", "frames": 12, "repeat": 1},
                                          {**seg, "stage": "PIP", "frames": 10, "repeat": 2},
                                          {**seg, "stage": "SRP", "frames": 8, "repeat": 1}]},
            {"kind": "srp", "segments": [{**seg, "stage": "SRP", "frames": 10, "repeat": 1}]},
        ],
    }
    rows = stage_composition(manifest)
    assert [r["stage"] for r in rows] == ["SRP", "PIP"]
    assert rows[0]["share"] == pytest.approx(0.75)
    assert rows[1]["share_repeated"] == pytest.approx(0.4)
    assert (rows[0]["frames_full"], rows[0]["frames_srp"]) == (20, 10)
