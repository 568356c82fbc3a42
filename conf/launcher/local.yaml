# The sweep in this process: MJX batches split over every local device (all GPUs of the host,
# CUDA_VISIBLE_DEVICES picks them), or native MuJoCo on a process pool of the host's cores.
name: local
