"""The recorder's output directory: made, checked, and left by no dead writer RECORDING."""

from __future__ import annotations

import pytest

from craft_ros.bags.layout import open_out_dir
from craft_ros.errors import ConfigError


def test_the_output_directory_is_made_and_resolved(tmp_path):
    path, warnings = open_out_dir(str(tmp_path / "a" / ".." / "bags"))
    assert path == (tmp_path / "bags").resolve()
    assert path.is_dir()
    assert warnings == []


def test_a_file_in_the_way_is_a_one_line_config_error(tmp_path):
    (tmp_path / "bags").write_text("not a directory")
    with pytest.raises(ConfigError, match=r"^cannot create out_dir .*bags: ") as info:
        open_out_dir(str(tmp_path / "bags"))
    assert "\n" not in str(info.value)
