"""What measures: the held-out evaluation of every agent (:mod:`.evaluate`), the
environment and training throughput benchmarks (:mod:`.bench_env`, :mod:`.bench_rl`), the
planners against peer optimiser libraries (:mod:`.bench_optimizers`, the peers' adapters
in :mod:`.optimizer_peers`) and the env soak test (:mod:`.soak`: in-process invariants in
:mod:`.soak_invariants`, kill -9 / resume in :mod:`.soak_faults`, the report in
:mod:`.soak_report`)."""
