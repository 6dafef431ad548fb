"""The object catalog: names, labels, object sets and lookup errors."""

from __future__ import annotations

import dataclasses
import re

import pytest

from craft_ros.catalog import (
    CATALOG,
    CatalogObject,
    ObjectSet,
    Shape,
    get_object,
    objects_in,
    resolve_objects,
)
from craft_ros.errors import ConfigError

GRIPPER_OPENING = 0.08


def test_catalog_has_enough_objects():
    assert len(CATALOG) >= 20


def test_names_are_unique_snake_case():
    names = [o.name for o in CATALOG]
    assert names
    assert len(set(names)) == len(names)
    for name in names:
        assert re.fullmatch(r"[a-z][a-z0-9]*(_[a-z0-9]+)*", name), name


def test_labels_are_unique_colour_plus_noun():
    labels = [o.label for o in CATALOG]
    assert labels
    assert len(set(labels)) == len(labels), sorted(labels)
    for o in CATALOG:
        assert o.label == f"{o.colour} {o.noun}"
        assert o.colour
        assert o.noun


def test_seen_and_novel_sets_partition_the_catalog():
    seen, novel = objects_in(ObjectSet.SEEN), objects_in(ObjectSet.NOVEL)
    assert seen
    assert novel
    assert {o.name for o in seen}.isdisjoint(o.name for o in novel)
    assert len(seen) + len(novel) == len(CATALOG)
    assert all(o.object_set is ObjectSet.SEEN for o in seen)
    assert all(o.object_set is ObjectSet.NOVEL for o in novel)
    # Catalog order is kept.
    assert list(seen) == [o for o in CATALOG if o.object_set is ObjectSet.SEEN]


def test_novel_labels_are_not_seen_labels():
    seen_labels = {o.label for o in objects_in(ObjectSet.SEEN)}
    novel = objects_in(ObjectSet.NOVEL)
    assert novel
    assert all(o.label not in seen_labels for o in novel)


def test_objects_are_well_formed():
    assert CATALOG
    for o in CATALOG:
        assert len(o.rgba) == 4
        assert all(0.0 <= c <= 1.0 for c in o.rgba), o.name
        assert o.mass > 0, o.name
        assert isinstance(o.shape, Shape)
        assert (o.shape is Shape.MESH) == bool(o.mesh), o.name
        if o.shape is not Shape.MESH:
            assert o.size[0] > 0, o.name


def test_primitives_fit_the_gripper_along_some_axis():
    primitives = [o for o in CATALOG if o.shape is not Shape.MESH]
    assert primitives
    for o in primitives:
        # Boxes: any extent; cylinder, sphere, capsule: the diameter.
        widths = o.size if o.shape is Shape.BOX else (2 * o.size[0],)
        assert min(widths) <= GRIPPER_OPENING, o.name


def test_get_object_returns_the_catalog_entry():
    assert CATALOG
    for o in CATALOG:
        assert get_object(o.name) is o


@pytest.mark.parametrize("name", ["no_such_thing", "", "Red_Cube", "red cube"])
def test_get_object_unknown_raises_config_error_naming_it(name):
    with pytest.raises(ConfigError, match=re.escape(f"unknown object {name!r}")) as info:
        get_object(name)
    assert "red_cube" in str(info.value)  # the message lists the known names
    assert isinstance(info.value, ValueError)


def test_resolve_objects_empty_means_every_seen_object():
    assert resolve_objects([]) == objects_in(ObjectSet.SEEN)
    assert resolve_objects(()) == objects_in(ObjectSet.SEEN)


def test_resolve_objects_keeps_order_and_allows_novel():
    got = resolve_objects(["black_cube", "red_cube", "yellow_duck"])
    assert [o.name for o in got] == ["black_cube", "red_cube", "yellow_duck"]
    assert isinstance(got, tuple)


def test_resolve_objects_unknown_name_raises():
    with pytest.raises(ConfigError, match="unknown object 'bogus'"):
        resolve_objects(["red_cube", "bogus"])


def test_model_key_changes_with_size_shape_and_mesh():
    cube = get_object("red_cube")
    assert cube.model_key == dataclasses.replace(cube, colour="blue", name="x").model_key
    assert cube.model_key != dataclasses.replace(cube, size=(0.045, 0.045, 0.046)).model_key
    assert cube.model_key != dataclasses.replace(cube, size=(0.05, 0.045, 0.045)).model_key
    assert cube.model_key != dataclasses.replace(cube, shape=Shape.CYLINDER).model_key
    duck = get_object("yellow_duck")
    assert duck.model_key != dataclasses.replace(duck, mesh="other.obj").model_key


def test_model_keys_distinguish_catalog_geometries():
    geometries = {(o.shape, o.mesh, o.size) for o in CATALOG}
    keys = {o.model_key for o in CATALOG}
    assert len(keys) == len(geometries)


def test_catalog_object_is_frozen():
    o = get_object("red_cube")
    assert isinstance(o, CatalogObject)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.name = "x"  # type: ignore[misc]
