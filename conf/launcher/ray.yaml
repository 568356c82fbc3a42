# One sweep over a Ray cluster: one Ray task per work unit of whole store shards, each writing
# only its shards into one store (a path every node mounts at the same place, or an fsspec URL
# such as s3://bucket/maps/mug.zarr). Ray schedules, places and retries; re-running the same
# command fills what a dead worker or node left.
#   taskpose-sweep launcher=ray launcher.address=auto store=/shared/maps/grasp/mug.zarr object=mug
#   taskpose-sweep launcher=ray sim=native grid=quickstart      # no address: a local Ray on this machine
name: ray
address: null         # auto (on a node of a running cluster), HEAD:6379, ray://HEAD:10001; null: start a local Ray
num_cpus: 0           # cores of the local Ray instance; 0: all
shards_per_unit: 1    # shards per Ray task
cpus_per_unit: 1      # cores per task where the cluster has no GPU (the native pool's size)
max_retries: 3        # Ray's retries of a task whose worker or node died
