"""The sim's step schedule: exact sim time, the publication grid, pacers."""

from __future__ import annotations

from craft_ros.sim_schedule import Pacer, Rates, due_at, sim_time_ns


def test_the_sim_never_steps_past_a_pacers_progress_plus_its_lead():
    """Sim time is exact on the step grid, and a lead of one period holds the sim exactly at
    the pacer's next message."""
    assert sim_time_ns(24, 240) == 100_000_000  # 0.1 s to the nanosecond
    assert [sim_time_ns(k, 240) for k in (8, 16)] == [33_333_333, 66_666_666]
    step = 1_000_000_000 // 240
    pacer = Pacer("/craft/policy/progress", int(0.1 * 1e9))
    assert not pacer.behind(sim_time_ns(25, 240), step)  # not heard from: not live
    pacer.progress_ns = sim_time_ns(24, 240)
    assert not pacer.behind(sim_time_ns(48, 240), step)  # may step onto the next tick
    assert pacer.behind(sim_time_ns(49, 240), step)  # and no further
    joints = Pacer("/craft/motion/progress", int(0.0333333 * 1e9))  # rounded lead
    joints.progress_ns = sim_time_ns(16, 240)
    assert not joints.behind(sim_time_ns(24, 240), step)  # 33_333_334 ns on: still allowed
    assert joints.behind(sim_time_ns(25, 240), step)


def test_a_repeated_heartbeat_is_no_progress_a_release_is():
    pacer = Pacer("/craft/motion/progress", 1)
    pacer.on_progress(5)
    moved = pacer.wall
    assert (pacer.progress_ns, moved > 0) == (5, True)
    pacer.on_progress(5)  # the same stamp again (a heartbeat)
    pacer.on_progress(4)  # an older one
    assert (pacer.progress_ns, pacer.wall) == (5, moved)
    pacer.on_progress(0)  # released
    assert pacer.progress_ns == -1
    assert pacer.wall >= moved


def test_the_publication_schedule_is_an_exact_grid_of_steps():
    cfg = Rates(240, 0, 120, 30)  # the sim's defaults (clock 0: every step)
    dues = [due_at(k, cfg) for k in range(1, 241)]
    assert sum(d.clock for d in dues) == 240
    assert sum(d.joints for d in dues) == 120
    assert [k for k, d in enumerate(dues, 1) if d.cameras] == list(range(8, 241, 8))
    assert [k for k, d in enumerate(dues, 1) if d.diagnostics] == [240]
    slow = Rates(240, 60, 120, 30)
    assert [k for k in range(1, 13) if due_at(k, slow).published] == [2, 4, 6, 8, 10, 12]
    assert not due_at(1, slow).published
