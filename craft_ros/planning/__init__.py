"""Motion planning for the Panda, one idea a module (import from the module itself):

- ``options``: PlanningFailure and PlanningError, PlannerOptions and PlanInfo, Limits, and the
  start/goal checks every planner makes;
- ``joint_space``: OMPL RRTConnect between configurations (plan_joint_path), to a pose
  (plan_to_pose, solve_goal), seed_ompl and interpolate_path;
- ``cartesian``: straight TCP lines (plan_cartesian) and cartesian_deviation;
- ``timing``: time parameterisation, toppra along a spline (smooth_time_parameterize, Timing,
  TimingInfo, load_timing) with ruckig's rest-to-rest fallback (time_parameterize), SAMPLE_HZ.

``options`` imports none of the others; ``joint_space``, ``cartesian`` and ``timing`` import
``options``, and ``cartesian`` ``joint_space``.
"""
