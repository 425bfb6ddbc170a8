# Dask configuration of a bridgenav cluster (scheduler and workers), for `--runner dask`.
#
# Every host mounts the warehouse and the log folder at the same paths, has this repository
# installed at the same commit (`pip install -e .`; stage fingerprints hash the source) and
# reaches one Prefect server:
#     prefect server start --host 0.0.0.0                       # once, e.g. on the scheduler host
#     export PREFECT_API_URL=http://prefect-host:4200/api       # on every host
#     export DASK_CONFIG=$BRIDGENAV_REPO/infra/dask-cluster.yaml
#     dask scheduler --port 8786                                # one host
#     dask worker tcp://scheduler-host:8786 --nworkers 8 --nthreads 1 --memory-limit 6GiB
#         # each worker host: one process per core; memory: see README, Sizing
# Then from any host with the same mounts:
#     bridgenav --warehouse /data/wh nightly --logs /data/logs \
#         --runner dask --dask-address tcp://scheduler-host:8786
#
# One thread per worker process: each stage decodes and computes with two threads of its own,
# and the nanny limits OpenMP/BLAS to one thread per process.
distributed:
  scheduler:
    # A log whose stage kills two workers (out of memory, say) fails instead of taking more.
    allowed-failures: 1
  comm:
    timeouts:
      # Worker hosts that start after the scheduler still join.
      connect: 60s
  worker:
    memory:
      # Results passed between stages are small (summaries, label images); what a stage holds
      # while it runs cannot be spilled, so a worker pauses late and is restarted only near
      # its limit.
      target: false
      spill: false
      pause: 0.85
      terminate: 0.95
