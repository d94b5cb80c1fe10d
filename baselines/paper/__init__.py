"""The reproduction of the paper's experiment (Table 3, Figures 3-6), on top of
:mod:`baselines.planning` and :mod:`baselines.runs`.

- :mod:`.experiment`: the runs of Table 3, their statistics and tables;
- :mod:`.figures`: the paper's figures from the runs;
- :mod:`.open_points`: the points the paper leaves open, our readings of each, and their
  sensitivity table.
"""
