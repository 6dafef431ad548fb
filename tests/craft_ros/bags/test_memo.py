"""Bags are read once inside once_per_bag() and only while unchanged; never outside it."""

from __future__ import annotations

from craft_ros.bags.memo import once_per_bag, remembered


def test_results_are_kept_inside_only_and_only_for_an_unchanged_bag(tmp_path):
    bag = tmp_path / "ep"
    bag.mkdir()
    (bag / "a.mcap").write_bytes(b"1234")
    calls: list[int] = []

    def compute() -> int:
        calls.append(1)
        return len(calls)

    assert remembered("verify", bag, (), compute) == 1
    assert remembered("verify", bag, (), compute) == 2  # outside: nothing kept
    with once_per_bag():
        assert remembered("verify", bag, (), compute) == 3
        assert remembered("verify", bag, (), compute) == 3
        assert remembered("verify", bag, ("other",), compute) == 4  # other arguments
        assert remembered("scan", bag, (), compute) == 5  # another question
        (bag / "a.mcap").write_bytes(b"12345")  # the bag changed
        assert remembered("verify", bag, (), compute) == 6
        with once_per_bag():  # nested: the same store
            assert remembered("verify", bag, (), compute) == 6
    assert remembered("verify", bag, (), compute) == 7
