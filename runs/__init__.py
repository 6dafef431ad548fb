"""Runs: what a collection, an evaluation or an experiment does with worker graphs.

Between the graphs (nodes, launch_py) and the `craft` command: a `Job` says what each worker
graph runs and how its results are read (runs.collection, runs.evaluation), a `WorkerPool`
runs a job's graphs (runs.pool: this machine; runs.ray_pool: a Ray cluster), supervised by the
one restart policy (runs.restarts) and resumed by the one rule (an item with a result is
done, whichever backend made it). The experiment runner (runs.experiment) drives both jobs.
craft_cli parses arguments into these configs and picks the pool.
"""
