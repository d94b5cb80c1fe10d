"""The ``uav-tw`` command.

Subcommands, one module each (``add_parser(subparsers)`` and ``run(args) -> int``):
:mod:`~agents.cli.reproduce` (the paper's Table 3 and Figures 3-6),
:mod:`~agents.cli.readings` (Table 3 under each combination of readings of the paper's
open points), :mod:`~agents.cli.plan` (one scenario, one algorithm, its paths and
curves), :mod:`~agents.cli.render` (fly one episode with the straight-line agent and
write a GIF), :mod:`~agents.cli.train` (PPO with SB3 or, ``--engine rllib``, RLlib),
:mod:`~agents.cli.evaluate` (every agent on the same held-out scenarios) and
:mod:`~agents.cli.bench` (``env|rl|optimizers|soak``). Every command that writes files
prints where. The flags of ``reproduce``, ``plan``, ``readings``, ``evaluate`` and
``train`` are the fields of their config dataclasses (:mod:`agents.cli.config_flags`), so
each default lives in one place.

Every option's help says its default (and its choices, in the usage metavar or the
text). Bad input ends the command with one line on stderr,
``uav-tw COMMAND: error: ...``, exit status 2 and nothing written
(:mod:`agents.cli.errors`): an argument argparse refuses, an ``--out`` that names an
existing file, lies under one or cannot be created or written
(:mod:`agents.cli.out_folder`), ``plan --algorithm`` with more than one algorithm
(``plan`` plans one; ``reproduce --algorithms`` runs several), a missing extra (the
message names it; :mod:`agents.cli.extras`, checked before a sweep starts).
"""

from .dispatch import main
from .parser import HelpFormatter, build_parser

_HelpFormatter = HelpFormatter  # the name the tests of the help texts import

__all__ = ["build_parser", "main"]
