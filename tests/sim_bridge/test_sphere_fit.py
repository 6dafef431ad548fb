"""The sphere-fitting script reproduces craft_ros.panda_spheres' table, within its tolerances."""

from __future__ import annotations

import os

import numpy as np
import pytest

from craft_ros.panda_spheres import LINK_SPHERES
from sim_bridge.sphere_fit import (
    MESH_DIR,
    MESH_OF,
    TOLERANCE_M,
    as_python,
    fit_link,
    load_obj,
    protrusion,
)


@pytest.fixture(scope="module")
def fitted() -> dict[str, np.ndarray]:
    return {link: fit_link(load_obj(os.path.join(MESH_DIR, name)), TOLERANCE_M[link])
            for link, name in MESH_OF.items()}


def test_the_script_prints_the_table_in_panda_spheres_py(fitted):
    # Exactly: the table is the script's output (millimetres, deterministic seeds).
    assert {k: tuple(map(tuple, v)) for k, v in fitted.items()} == {
        k: v for k, v in LINK_SPHERES.items() if k in MESH_OF}
    namespace: dict[str, object] = {}
    exec(as_python(fitted), namespace)  # the printed literal is the same table
    assert namespace["LINK_SPHERES"] == {k: v for k, v in LINK_SPHERES.items() if k in MESH_OF}


@pytest.mark.parametrize("link", sorted(MESH_OF))
def test_spheres_stay_within_the_tolerance_of_the_hull(fitted, link):
    mesh = load_obj(os.path.join(MESH_DIR, MESH_OF[link]))
    assert protrusion(mesh, fitted[link]) <= TOLERANCE_M[link] + 1e-9
