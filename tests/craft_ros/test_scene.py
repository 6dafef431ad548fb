"""Seeded scene sampling: determinism, split streams, layout validity and distributions."""

from __future__ import annotations

import itertools
import json
import math

import pytest

from craft_ros.catalog import CatalogObject, ObjectSet, get_object, objects_in
from craft_ros.errors import SceneError
from craft_ros.geometry import Pose
from craft_ros.scene import (
    HOME_Q,
    TABLE_PALETTE,
    TRAIN_DISTRIBUTION,
    ZEROSHOT_DISTRIBUTION,
    Region,
    Scene,
    SettledState,
    distribution_for,
    footprint_radius,
    sample_scene,
    scene_objects,
    scene_rng,
)
from craft_ros.types import Split

SEEN = objects_in(ObjectSet.SEEN)
TARGETS = (get_object("red_cube"), get_object("yellow_can"), get_object("black_cube"))
SEEDS = range(300)


def content(scene: Scene) -> tuple[object, ...]:
    """Everything sampled, without the (seed, split) labels."""
    return scene.objects, scene.target, scene.arm_start, scene.appearance


def inside(region: Region, x: float, y: float, r: float = 0.0, eps: float = 1e-12) -> bool:
    return (region.x[0] + r - eps <= x <= region.x[1] - r + eps
            and region.y[0] + r - eps <= y <= region.y[1] - r + eps)


def try_sample(seed: int, split: Split, candidates=SEEN, targets=None) -> Scene:
    return sample_scene(seed, split, candidates, targets)


@pytest.fixture(scope="module")
def scenes() -> dict[Split, list[Scene]]:
    out: dict[Split, list[Scene]] = {}
    for split in Split:
        out[split] = [try_sample(s, split) for s in SEEDS]  # every seed samples
    return out


@pytest.fixture(scope="module")
def by_seed(scenes) -> dict[int, dict[Split, Scene]]:
    """Scenes of the seeds that sampled in every split."""
    table: dict[int, dict[Split, Scene]] = {}
    for split, scs in scenes.items():
        for sc in scs:
            table.setdefault(sc.seed, {})[split] = sc
    assert all(len(row) == len(Split) for row in table.values())
    assert len(table) == len(SEEDS)
    return table


def test_distributions_per_split():
    assert distribution_for(Split.TRAIN) is TRAIN_DISTRIBUTION
    assert distribution_for(Split.TEST) is TRAIN_DISTRIBUTION
    assert distribution_for(Split.ZEROSHOT) is ZEROSHOT_DISTRIBUTION
    tr, zs = TRAIN_DISTRIBUTION.region, ZEROSHOT_DISTRIBUTION.region
    # The zero-shot region strictly contains the train region.
    assert zs.x[0] < tr.x[0] < tr.x[1] < zs.x[1]
    assert zs.y[0] < tr.y[0] < tr.y[1] < zs.y[1]


@pytest.mark.parametrize("split", list(Split))
def test_same_seed_and_split_give_identical_scene(split):
    for seed in (0, 1, 17, 2**31, 2**40 + 3):
        a = sample_scene(seed, split, SEEN, TARGETS)
        b = sample_scene(seed, split, SEEN, TARGETS)
        assert a == b
        assert a.to_dict() == b.to_dict()
        assert (a.seed, a.split) == (seed, split)


def test_same_seed_different_splits_never_give_the_same_scene(by_seed):
    for seed, row in by_seed.items():
        for s1, s2 in itertools.combinations(list(Split), 2):
            a, b = row[s1], row[s2]
            assert content(a) != content(b), (seed, s1, s2)
            assert a.objects != b.objects, (seed, s1, s2)
            assert a.arm_start != b.arm_start, (seed, s1, s2)


def test_different_seeds_give_different_scenes(scenes):
    for split in Split:
        layouts = {sc.objects for sc in scenes[split]}
        assert len(layouts) == len(scenes[split])
        assert len({sc.seed for sc in scenes[split]}) == len(scenes[split])


def test_scene_rng_streams_are_split_specific_and_reproducible():
    draws = {split: scene_rng(5, split).random(4).tolist() for split in Split}
    assert len({tuple(v) for v in draws.values()}) == len(Split)
    assert scene_rng(5, Split.TEST).random(4).tolist() == draws[Split.TEST]


@pytest.mark.parametrize("seed", [-1, -100])
def test_negative_seed_raises(seed):
    with pytest.raises(SceneError, match=f"seed must be >= 0, got {seed}"):
        sample_scene(seed, Split.TRAIN, SEEN)


def test_negative_seed_raises_in_scene_rng():
    with pytest.raises(SceneError, match="seed must be >= 0"):
        scene_rng(-1, Split.ZEROSHOT)


def test_no_candidates_raises():
    with pytest.raises(SceneError, match="no target candidates"):
        sample_scene(0, Split.TRAIN, ())


def test_object_count_names_and_target(scenes):
    counts = set()
    for split in Split:
        for sc in scenes[split]:
            names = [o.name for o in sc.objects]
            counts.add(len(names))
            assert 4 <= len(names) <= 6
            assert len(set(names)) == len(names)
            assert sc.target in names
            assert set(names) <= {o.name for o in SEEN}
    assert counts == {4, 5, 6}


def test_target_is_one_of_the_given_targets():
    target_names = {o.name for o in TARGETS}
    chosen = set()
    for split in Split:
        sampled = [try_sample(seed, split, SEEN, TARGETS) for seed in range(100)]
        ok = [sc for sc in sampled if sc is not None]
        assert len(ok) == 100
        for sc in ok:
            assert sc.target in target_names
            assert sc.target in [o.name for o in sc.objects]
            chosen.add(sc.target)
            # Non-target objects come from the candidates.
            others = {o.name for o in sc.objects} - {sc.target}
            assert others <= {o.name for o in SEEN}
    assert chosen == target_names


def test_target_is_not_always_first(scenes):
    positions = {[o.name for o in sc.objects].index(sc.target) for sc in scenes[Split.TRAIN]}
    assert len(positions) > 1


def test_duplicate_candidates_are_deduplicated():
    doubled = SEEN + SEEN
    ok = [sc for sc in (try_sample(seed, Split.TRAIN, doubled) for seed in range(30)) if sc]
    assert len(ok) >= 25
    for sc in ok:
        names = [o.name for o in sc.objects]
        assert len(set(names)) == len(names)
        assert sc == sample_scene(sc.seed, Split.TRAIN, SEEN)


def test_few_candidates_give_fewer_objects():
    few = SEEN[:2]
    for seed in range(20):
        sc = sample_scene(seed, Split.TRAIN, few)
        assert sorted(o.name for o in sc.objects) == sorted(o.name for o in few)


@pytest.mark.parametrize("split", list(Split))
def test_footprints_do_not_overlap_and_stay_in_region(scenes, split):
    dist = distribution_for(split)
    for sc in scenes[split]:
        objs = scene_objects(sc)
        assert [o.name for o in objs] == [o.name for o in sc.objects]
        radii = {o.name: footprint_radius(o) for o in objs}
        for p in sc.objects:
            assert inside(dist.region, p.x, p.y, radii[p.name]), (sc.seed, p)
            assert -math.pi <= p.yaw <= math.pi
        for a, b in itertools.combinations(sc.objects, 2):
            gap = math.hypot(a.x - b.x, a.y - b.y) - radii[a.name] - radii[b.name]
            assert gap >= dist.min_gap - 1e-12, (sc.seed, a.name, b.name, gap)


def test_zeroshot_covers_a_wider_region_than_train(scenes):
    train_region = TRAIN_DISTRIBUTION.region
    train_pts = [(o.x, o.y) for sc in scenes[Split.TRAIN] for o in sc.objects]
    zs_pts = [(o.x, o.y) for sc in scenes[Split.ZEROSHOT] for o in sc.objects]
    assert train_pts
    assert zs_pts
    assert all(inside(train_region, x, y) for x, y in train_pts)
    outside = [p for p in zs_pts if not inside(train_region, x=p[0], y=p[1])]
    assert len(outside) > 0.05 * len(zs_pts)
    # ... on every side.
    xs, ys = [p[0] for p in zs_pts], [p[1] for p in zs_pts]
    assert min(xs) < train_region.x[0]
    assert max(xs) > train_region.x[1]
    assert min(ys) < train_region.y[0]
    assert max(ys) > train_region.y[1]


@pytest.mark.parametrize("split", list(Split))
def test_arm_start_within_jitter_of_home(scenes, split):
    jitter = distribution_for(split).arm_jitter
    largest = 0.0
    for sc in scenes[split]:
        assert len(sc.arm_start) == len(HOME_Q) == 7
        for q, home in zip(sc.arm_start, HOME_Q, strict=True):
            assert abs(q - home) <= jitter
            largest = max(largest, abs(q - home))
    # The jitter is actually used (uniform over +-jitter).
    assert largest > 0.9 * jitter


def test_zeroshot_arm_jitter_is_wider(scenes):
    def spread(split: Split) -> float:
        return max(abs(q - h) for sc in scenes[split]
                   for q, h in zip(sc.arm_start, HOME_Q, strict=True))
    assert spread(Split.ZEROSHOT) > TRAIN_DISTRIBUTION.arm_jitter


def test_appearance_follows_the_distribution(scenes):
    for split in Split:
        dist = distribution_for(split)
        for sc in scenes[split]:
            a = sc.appearance
            if dist.table_hue_palette:
                assert a.table_rgba in TABLE_PALETTE
            assert a.table_rgba[3] == 1.0
            assert a.background_rgba[3] == 1.0
            assert math.hypot(*a.light_direction) == pytest.approx(1.0, abs=1e-12)
            elevation = math.asin(a.light_direction[2])
            lo, hi = dist.light_elevation
            assert lo - 1e-9 <= elevation <= hi + 1e-9
            assert dist.ambient[0] <= a.ambient <= dist.ambient[1]
            assert 0.4 <= a.diffuse <= 0.7
    zs_tables = {sc.appearance.table_rgba for sc in scenes[Split.ZEROSHOT]}
    assert not zs_tables <= set(TABLE_PALETTE)


def test_placed_and_to_dict():
    sc = sample_scene(3, Split.TEST, SEEN, TARGETS)
    assert sc.placed(sc.target).name == sc.target
    with pytest.raises(SceneError, match="'nope' is not in scene seed=3 split=test"):
        sc.placed("nope")
    d = json.loads(json.dumps(sc.to_dict()))
    assert d["seed"] == 3
    assert d["split"] == "test"
    assert d["target"] == sc.target
    assert [o["name"] for o in d["objects"]] == [o.name for o in sc.objects]
    assert d["arm_start"] == list(sc.arm_start)
    assert d["appearance"]["table_rgba"] == list(sc.appearance.table_rgba)


def test_scene_meta_does_not_affect_equality():
    a = sample_scene(9, Split.TRAIN, SEEN)
    b = Scene(a.seed, a.split, a.objects, a.target, a.arm_start, a.appearance,
              meta={"note": "x"})
    assert a == b


@pytest.mark.parametrize(("name", "expected"), [
    ("red_cube", 0.5 * math.hypot(0.045, 0.045)),
    ("blue_block", 0.5 * math.hypot(0.035, 0.07)),
    ("green_cylinder", 0.022),
    ("orange_ball", 0.028),
    ("pink_capsule", 0.02 + 0.025),
    ("yellow_duck", 0.05),
])
def test_footprint_radius(name, expected):
    assert footprint_radius(get_object(name)) == pytest.approx(expected, rel=1e-12)


def test_footprint_radius_covers_box_corners():
    boxes: list[CatalogObject] = [o for o in SEEN if o.shape.value == "box"]
    assert boxes
    for o in boxes:
        sx, sy, _ = o.size
        assert footprint_radius(o) >= max(sx, sy) / 2


def test_settled_state_round_trips_and_names_what_is_malformed():
    state = SettledState({"red_cube": Pose((0.5, 0.1, 0.02), (0.0, 0.0, 0.38268343, 0.92387953))},
                         (0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.785))
    assert SettledState.from_dict(json.loads(json.dumps(state.to_dict()))) == state
    with pytest.raises(SceneError, match="malformed settled state"):
        SettledState.from_dict({"objects": {"red_cube": [1, 2]}, "arm": []})
    with pytest.raises(SceneError, match=r"malformed settled state.*arm"):
        SettledState.from_dict({"objects": {}})
