"""The grasp label cache: keys, round trips, corrupt and foreign files, unwritable places."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from craft_ros.atomic import stale_temporaries
from craft_ros.catalog import CATALOG, ObjectSet, get_object, objects_in
from craft_ros.errors import ConfigError, CraftError
from craft_ros.grasp_cache import (
    ANNOTATION_OVERRIDES,
    SHIPPED_LABELS,
    CacheStatus,
    CorruptCacheError,
    GraspCache,
    annotation_params,
    label_key,
)
from craft_ros.grasps import AnnotationParams, AnnotationResult, Grasp, GraspError
from tests.craft_ros.test_grasps import top_down

PARAMS = AnnotationParams()


def test_corrupt_cache_error_is_a_grasp_error() -> None:
    assert issubclass(CorruptCacheError, GraspError)
    assert issubclass(CorruptCacheError, CraftError)


def _result(n: int = 3) -> AnnotationResult:
    grasps = tuple(Grasp(top_down((0.001 * k, 0.0, 0.0), yaw=0.1 * k), 0.04 + 0.001 * k, 0.02,
                         0.05, 0.75, ((0.02, 0.0, 0.0), (-0.02, 0.0, 0.0))) for k in range(n))
    return AnnotationResult(grasps, 1234, 567, 0.5)


class Counter:
    """A compute() that counts its calls."""

    def __init__(self, result: AnnotationResult) -> None:
        self.result, self.calls = result, 0

    def __call__(self) -> AnnotationResult:
        self.calls += 1
        return self.result


def test_cache_miss_then_hit_round_trips(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path / "cache")
    obj, compute = get_object("red_cube"), Counter(_result())
    first = cache.get_or_annotate(obj, PARAMS, compute)
    assert first.status is CacheStatus.MISS
    second = cache.get_or_annotate(obj, PARAMS, compute)
    assert second.status is CacheStatus.HIT
    assert compute.calls == 1
    assert second.result == compute.result
    assert second.path == cache.path(obj, PARAMS)
    assert not list(stale_temporaries(second.path.parent))  # the temporary was renamed
    forced = cache.get_or_annotate(obj, PARAMS, compute, force=True)
    assert forced.status is CacheStatus.FORCED
    assert compute.calls == 2


def test_cache_is_keyed_by_model_and_params(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path)
    obj, compute = get_object("red_cube"), Counter(_result())
    cache.get_or_annotate(obj, PARAMS, compute)
    bigger = dataclasses.replace(obj, size=(0.05, 0.05, 0.05))
    assert cache.get_or_annotate(bigger, PARAMS, compute).status is CacheStatus.MISS
    recoloured = dataclasses.replace(obj, name="teal_cube", rgba=(0.0, 0.5, 0.5, 1.0))
    assert cache.get_or_annotate(recoloured, PARAMS, compute).status is CacheStatus.HIT
    finer = dataclasses.replace(PARAMS, friction=0.3)
    assert cache.get_or_annotate(obj, finer, compute).status is CacheStatus.MISS
    assert compute.calls == 3
    assert label_key(obj, PARAMS) != label_key(bigger, PARAMS)


def test_corrupt_cache_file_is_reannotated(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path)
    obj, compute = get_object("blue_block"), Counter(_result())
    path = cache.get_or_annotate(obj, PARAMS, compute).path
    path.write_bytes(path.read_bytes()[:100])  # truncated
    with pytest.raises(CorruptCacheError, match=path.name):
        cache.load(obj, PARAMS)
    out = cache.get_or_annotate(obj, PARAMS, compute)
    assert out.status is CacheStatus.CORRUPT
    assert path.name in out.problem
    assert compute.calls == 2
    assert cache.load(obj, PARAMS) == compute.result  # rewritten and readable again
    path.write_text("not a zip file")
    assert cache.get_or_annotate(obj, PARAMS, compute).status is CacheStatus.CORRUPT


def test_cache_file_of_another_model_is_rejected(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path)
    a, b = get_object("red_cube"), get_object("black_cube")
    src = cache.store(a, PARAMS, _result())
    cache.path(b, PARAMS).write_bytes(src.read_bytes())
    with pytest.raises(CorruptCacheError, match="does not match"):
        cache.load(b, PARAMS)


def test_empty_label_sets_are_cached(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path)
    obj = get_object("red_cube")
    cache.store(obj, PARAMS, AnnotationResult((), 10, 20, 0.1))
    assert cache.load(obj, PARAMS) == AnnotationResult((), 10, 20, 0.1)


def test_unwritable_cache_is_a_grasp_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cache = GraspCache(blocker / "cache")
    with pytest.raises(GraspError, match="cannot write"):
        cache.store(get_object("red_cube"), PARAMS, _result())


def test_labels_of_says_how_to_make_missing_labels(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path / "empty")
    with pytest.raises(ConfigError, match="run `craft annotate yellow_can`"):
        cache.labels_of("yellow_can")


# Cache file names (key prefixes) of the default-parameter labels, as shipped collections and
# caches hold them: a per-object override must not move any of them.
DEFAULT_KEYS = {
    "red_cube": "03e91f4ced4e66af1b220ae29e932d84",
    "blue_block": "37a52102fff668ad1b2a17268906c92a",
    "green_cylinder": "e424a0cca831577a795772aba7f1008a",
    "yellow_can": "f64d2db86eabe9de7649c4761cc3dce7",
    "orange_ball": "4fe5a8a1a0e0a392ed8ab6ed41848d3b",
    "purple_bar": "f6177bbb99fe7323aed9d23ceecd5f04",
    "pink_capsule": "9ea55e07cd0a0140e7b5defb8576abcb",
    "brown_brick": "bd12266bbc5e1cfabfbb3393c10ec0e5",
    "grey_puck": "d7c9fde393978e4644aaf18ecc908157",
    "cyan_box": "02a5948895754164e2da97a3500caced",
    "white_lego": "148da7f1396ce28e1d484ad5574a89b9",
    "green_rock": "4dece6af1c187eb1c6fc25b27ec4b9cb",
    "blue_gem": "1b087506c6b7ab2912f0d8b080e015ea",
}


def test_only_the_duck_gets_other_annotation_parameters() -> None:
    for obj in CATALOG:
        if obj.name != "yellow_duck":
            assert annotation_params(obj) == PARAMS, obj.name
    for name, key in DEFAULT_KEYS.items():
        assert label_key(get_object(name), annotation_params(name))[:32] == key, name
    duck = get_object("yellow_duck")
    # Every surface point is a seed (the duck's cloud has about 1460 points).
    assert annotation_params(duck) == dataclasses.replace(PARAMS, seeds=2048)
    assert label_key(duck, annotation_params(duck)) != label_key(duck, PARAMS)


def test_annotation_overrides_name_catalog_objects_and_parameters() -> None:
    fields = {f.name for f in dataclasses.fields(AnnotationParams)}
    for name, override in ANNOTATION_OVERRIDES.items():
        assert get_object(name).name == name
        assert set(override) <= fields
    with pytest.raises(ConfigError, match="unknown object 'no_such_thing'"):
        annotation_params("no_such_thing")


def test_labels_of_reads_the_labels_of_the_objects_own_parameters(tmp_path: Path) -> None:
    cache = GraspCache(tmp_path / "cache")
    duck = get_object("yellow_duck")
    cache.store(duck, PARAMS, _result(2))  # default-parameter duck labels are not used
    with pytest.raises(ConfigError, match="no grasp labels for yellow_duck"):
        cache.labels_of("yellow_duck")
    cache.store(duck, annotation_params(duck), _result(4))
    assert len(GraspCache(tmp_path / "cache").labels_of("yellow_duck")) == 4
    cache.store(get_object("red_cube"), PARAMS, _result(3))
    assert len(cache.labels_of("red_cube")) == 3


def test_every_seen_object_ships_labels_of_its_own_parameters() -> None:
    """A changed model or parameter set moves the key: the shipped file must be remade
    (`craft annotate all --cache craft_ros/grasp_labels`), or collections annotate again."""
    shipped = GraspCache(SHIPPED_LABELS)
    for obj in objects_in(ObjectSet.SEEN):
        result = shipped.load(obj, annotation_params(obj))
        assert result is not None, obj.name
        assert len(result.grasps) > 50, obj.name
    current = {shipped.path(obj, annotation_params(obj)).name for obj in CATALOG}
    assert {p.name for p in SHIPPED_LABELS.iterdir()} <= current  # nothing stale ships


def test_a_miss_copies_the_shipped_labels_instead_of_annotating(tmp_path: Path) -> None:
    shipped = tmp_path / "shipped"
    GraspCache(shipped).store(get_object("red_cube"), PARAMS, _result(5))
    cache = GraspCache(tmp_path / "cache", shipped=shipped)
    obj, compute = get_object("red_cube"), Counter(_result(2))
    out = cache.get_or_annotate(obj, PARAMS, compute)
    assert (out.status, compute.calls, len(out.result.grasps)) == (CacheStatus.SHIPPED, 0, 5)
    assert out.path.exists()  # copied: the nodes read the cache directory only
    assert cache.get_or_annotate(obj, PARAMS, compute).status is CacheStatus.HIT
    assert cache.get_or_annotate(obj, PARAMS, compute, force=True).status is CacheStatus.FORCED
    assert compute.calls == 1
    other = get_object("blue_block")  # nothing shipped for it
    assert cache.get_or_annotate(other, PARAMS, compute).status is CacheStatus.MISS


def test_an_unreadable_shipped_file_is_annotated_like_a_miss(tmp_path: Path) -> None:
    shipped = tmp_path / "shipped"
    obj = get_object("red_cube")
    path = GraspCache(shipped).store(obj, PARAMS, _result(5))
    path.write_bytes(path.read_bytes()[:100])
    compute = Counter(_result(2))
    out = GraspCache(tmp_path / "cache", shipped=shipped).get_or_annotate(obj, PARAMS, compute)
    assert (out.status, compute.calls, len(out.result.grasps)) == (CacheStatus.MISS, 1, 2)
