"""What measures: the held-out evaluation of every agent (:mod:`.evaluate`), the
environment and training throughput benchmarks (:mod:`.bench`), the planners against peer
optimiser libraries (:mod:`.bench_optimizers`) and the env soak test (:mod:`.soak`)."""
