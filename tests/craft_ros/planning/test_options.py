"""PlannerOptions: its budgets and limits are validated."""

from __future__ import annotations

import pytest

from craft_ros.planning.options import PlannerOptions


@pytest.mark.parametrize(("options", "message"), [
    ({"max_iterations": 0}, r"^max_iterations must be an integer >= 1, got 0$"),
    ({"max_iterations": 2.5}, r"^max_iterations must be an integer >= 1, got 2\.5$"),
    ({"max_iterations": True}, r"^max_iterations must be an integer >= 1, got True$"),
    ({"simplify_steps": -1}, r"^simplify_steps must be an integer >= 0, got -1$"),
    ({"timeout": 0.0}, r"^timeout must be > 0 s, got 0\.0$"),
    ({"timeout": float("nan")}, r"^timeout must be > 0 s, got nan$"),
    ({"resolution": -0.1}, r"^resolution must be > 0 rad, got -0\.1$"),
    ({"range": -1.0}, r"^range must be >= 0 rad, got -1\.0$"),
])
def test_planner_options_are_validated(options, message):
    with pytest.raises(ValueError, match=message):
        PlannerOptions(**options)
