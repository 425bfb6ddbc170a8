# Prefect deployments of bridgenav.
#
# Serve them on one machine (no work pool; the process runs the schedules):
#     python -m flows.serve --warehouse /data/warehouse --logs /data/logs
# Or register them with a Prefect server and run them on a work pool:
#     prefect work-pool create bridgenav --type process
#     prefect --no-prompt deploy --all --prefect-file infra/prefect.yaml
#     prefect worker start --pool bridgenav
# BRIDGENAV_WAREHOUSE / BRIDGENAV_LOGS / BRIDGENAV_DASK_ADDRESS (the Dask scheduler of the
# per-log stages, e.g. tcp://dask-scheduler:8786) are read from the worker's environment.
name: bridgenav
prefect-version: 3.9.4

build: null
push: null
pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $BRIDGENAV_REPO }}"

deployments:
  - name: nightly
    description: Every log raw -> crops, maps, encoders, embeddings, evaluations (cached stages skip).
    entrypoint: flows/nightly.py:nightly_flow
    parameters:
      warehouse: "{{ $BRIDGENAV_WAREHOUSE }}"
      logs_dir: "{{ $BRIDGENAV_LOGS }}"
      train_methods: ["crossia"]
      evaluate_methods: ["sift", "pretrained", "crossia"]
      # The per-log stages on a Dask cluster (see infra/dask-cluster.yaml); without `address`
      # a local cluster of `workers` processes is started for the run; `kind: thread` runs
      # them one at a time in the flow's process.
      runner:
        kind: dask
        address: "{{ $BRIDGENAV_DASK_ADDRESS }}"
      segment_chunks: 4
    schedules:
      - cron: "0 2 * * *"
        timezone: UTC
    concurrency_limit: 1
    work_pool:
      name: bridgenav

  - name: retrain-on-new-photos
    description: Cheap check every 15 minutes; retrains, embeds and evaluates an environment only
      when its photos changed since its newest model.
    entrypoint: flows/retrain.py:retrain_flow
    parameters:
      warehouse: "{{ $BRIDGENAV_WAREHOUSE }}"
      method: crossia
    schedules:
      - interval: 900
    concurrency_limit: 1
    work_pool:
      name: bridgenav
