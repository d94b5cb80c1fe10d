"""Resumable sweeps, problem-agnostic, used by ``uav-tw reproduce`` and ``uav-tw evaluate``.

- :mod:`.sweep`: the resumable runner (a sweep's identity, its tasks, resuming);
- :mod:`.results_store`: the results files, written record by record;
- :mod:`.folder_lock`: one process at a time per output folder;
- :mod:`.worker_pool`: local worker processes, stopped cleanly on a signal;
- :mod:`.ray_backend`: the same tasks as Ray tasks (``--backend ray``).

It imports nothing of :mod:`baselines.optimizers`, :mod:`baselines.planning` or
:mod:`baselines.paper`.
"""
