"""The SRP study's design: arms, the data they need, the comparisons, validation."""

from __future__ import annotations

import pytest

from craft_ros.errors import ConfigError
from craft_ros.experiment import ArmKind, StudyDesign, evaluation_source, training_source

TASKS = ("yellow_can", "grey_puck")


def test_the_sweep_has_every_kind_at_every_n1_with_the_paper_ratios():
    d = StudyDesign(TASKS, (5, 10))
    by_key = {a.key: a for a in d.arms()}
    assert list(by_key) == ["n1_05/wo_srp", "n1_05/w_srp", "n1_05/upper",
                            "n1_10/wo_srp", "n1_10/w_srp", "n1_10/upper"]
    w = by_key["n1_10/w_srp"]
    assert (w.n1, w.n2, w.srp_tasks, w.eval_objects) == (10, 20, TASKS, TASKS)
    assert w.p_srp == pytest.approx(2 / 3)
    assert (by_key["n1_05/upper"].n1, by_key["n1_05/upper"].n2) == (15, 0)
    assert by_key["n1_05/wo_srp"].srp_tasks == ()
    assert [(n1, wo.key, w.key) for n1, wo, w in d.sweep_pairs()] == [
        (5, "n1_05/wo_srp", "n1_05/w_srp"), (10, "n1_10/wo_srp", "n1_10/w_srp")]
    # The largest arm sets what is collected; the others draw from the same pools.
    assert d.data_needed() == ({"yellow_can": 30, "grey_puck": 30},
                               {"yellow_can": 20, "grey_puck": 20})


def test_the_mixture_curve_holds_n1_plus_n2_fixed():
    d = StudyDesign(TASKS, (5,), (ArmKind.WO_SRP,), mixture_total=15,
                    mixture_p=(0.0, 0.33, 0.67, 0.8))
    mix = [a for a in d.arms() if a.kind is ArmKind.MIXTURE]
    assert [(a.n1, a.n2) for a in mix] == [(15, 0), (10, 5), (5, 10), (3, 12)]
    assert [a.key for a in mix] == ["mixture/p_00", "mixture/p_33", "mixture/p_67",
                                    "mixture/p_80"]
    assert mix[0].srp_tasks == ()
    assert mix[1].srp_tasks == TASKS
    assert d.data_needed() == ({"yellow_can": 15, "grey_puck": 15},
                               {"yellow_can": 12, "grey_puck": 12})


def test_the_novel_target_has_srp_data_only_and_is_evaluated_alone():
    d = StudyDesign(TASKS, (5, 10), (ArmKind.WO_SRP, ArmKind.W_SRP), novel="red_cylinder")
    by_key = {a.key: a for a in d.arms()}
    none, srp = by_key["novel/none"], by_key["novel/srp"]
    assert (none.n1, none.n2, none.full_tasks, none.srp_tasks) == (5, 0, TASKS, ())
    assert (srp.n1, srp.n2, srp.srp_tasks) == (5, 10, ("red_cylinder",))
    assert none.eval_objects == srp.eval_objects == ("red_cylinder",)
    full, srp_needed = d.data_needed()
    assert "red_cylinder" not in full
    assert srp_needed["red_cylinder"] == 10


def test_arms_with_the_same_mixture_share_one_training_and_one_evaluation():
    d = StudyDesign(TASKS, (5, 10), mixture_total=15, mixture_p=(0.0, 0.33, 0.67, 0.8),
                    novel="red_cylinder", upper_n1=(5,))
    arms = d.arms()
    by_key = {a.key: a for a in arms}
    assert "n1_10/upper" not in by_key  # upper_n1 limits the upper bound to N1 = 5
    trained = {a.key: training_source(a, arms).key for a in arms}
    evaluated = {a.key: evaluation_source(a, arms).key for a in arms}
    # p_srp = 0 at 15 is the upper bound at N1 = 5; p_srp = 0.67 is the w/ SRP arm there.
    assert trained["mixture/p_00"] == evaluated["mixture/p_00"] == "n1_05/upper"
    assert trained["mixture/p_67"] == evaluated["mixture/p_67"] == "n1_05/w_srp"
    assert trained["mixture/p_33"] == evaluated["mixture/p_33"] == "mixture/p_33"
    # The novel target's no-data arm is the w/o SRP policy, evaluated on the novel object.
    assert trained["novel/none"] == "n1_05/wo_srp"
    assert evaluated["novel/none"] == "novel/none"
    assert {k for k, v in trained.items() if k == v} == {
        "n1_05/wo_srp", "n1_05/w_srp", "n1_05/upper", "n1_10/wo_srp", "n1_10/w_srp",
        "mixture/p_33", "mixture/p_80", "novel/srp"}
    assert [a.key for a in d.headline()] == ["n1_05/wo_srp", "n1_05/w_srp"]
    # Only the collection the distinct arms need: 15 full-stage (upper at 5), 20 SRP (N1 = 10).
    assert d.data_needed() == ({"yellow_can": 15, "grey_puck": 15},
                               {"yellow_can": 20, "grey_puck": 20, "red_cylinder": 10})


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"tasks": ()}, "at least one task"),
    ({"tasks": ("a", "a")}, "tasks repeat"),
    ({"n1_sweep": (0,)}, "values >= 1"),
    ({"n1_sweep": (5, 5)}, "n1 values repeat"),
    ({"sweep_kinds": (ArmKind.MIXTURE,)}, "arms must be among"),
    ({"srp_ratio": 0}, "srp_ratio >= 1"),
    ({"mixture_total": 4, "mixture_p": (0.0, 0.9)}, "no full-stage episode"),
    ({"mixture_total": 3, "mixture_p": (0.0, 0.1)}, "too small to tell"),
    ({"mixture_total": 10, "mixture_p": (0.5,)}, "two or more values"),
    ({"novel": "grey_puck"}, "must not be a task"),
    ({"upper_n1": (10,)}, r"upper_n1 \[10\] are not sweep points \[5\]"),
])
def test_bad_designs_are_refused_naming_the_problem(kwargs, match):
    args = {"tasks": TASKS, "n1_sweep": (5,), **kwargs}
    with pytest.raises(ConfigError, match=match):
        StudyDesign(**args)
