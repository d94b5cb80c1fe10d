"""The path-planning problem of the UAVs, built on :mod:`baselines.optimizers`.

- :mod:`.problem`: the penalised path cost of candidate waypoints (Eqs 10-17), one compiled
  kernel per call (:mod:`.cost_kernels`);
- :mod:`.time_sync`: the paper's time adjustment (Eqs 18-20) and the one definition of
  flight time;
- :mod:`.planner`: :func:`~baselines.planning.planner.plan`, all UAVs' paths for one
  scenario (the paper's protocol and a joint one), documented as
  :func:`baselines.planner.plan`.

It imports the optimisers, never :mod:`baselines.runs` or :mod:`baselines.paper`.
"""
