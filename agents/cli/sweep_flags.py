"""What the two resumable sweeps, ``reproduce`` and ``evaluate``, share on the command
line: where the tasks run (``--workers``, ``--backend``, ``--ray-address``) and the
report printed when the sweep ends."""

from __future__ import annotations

import argparse

from .arg_types import positive_int
from .errors import CommandError

__all__ = ["add_pool_flags", "run_sweep"]


def add_pool_flags(parser: argparse.ArgumentParser) -> None:
    """``--workers``, ``--backend`` and ``--ray-address``
    (:func:`baselines.runs.sweep.run_resumable`)."""
    from baselines.runs.sweep import BACKENDS

    parser.add_argument("--workers", type=positive_int, default=None,
                        help="processes (default: all cores)")
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local: a process pool; ray: Ray tasks (the ray extra)")
    parser.add_argument("--ray-address", default=None,
                        help="an existing Ray cluster (default: start a local instance)")


def run_sweep(args: argparse.Namespace, config, run, write_outputs, table: str,
              results: str) -> int:
    """Run (or resume) the sweep ``run(config, out, workers=, backend=, ray_address=)``,
    write its outputs, print the table, every file written and the results file.

    :raises CommandError: the folder holds another sweep, or an extra is missing.
    """
    try:
        records = run(config, args.out, workers=args.workers, backend=args.backend,
                      ray_address=args.ray_address)
    except (ValueError, ImportError) as exc:
        raise CommandError(exc) from None
    written = write_outputs(records, config, args.out, figures=not args.no_figures)
    print((args.out / table).read_text())
    for name in written:
        print(f"wrote {(args.out / name).resolve()}")
    print(f"results: {(args.out / results).resolve()} ({len(records)} records)")
    return 0
