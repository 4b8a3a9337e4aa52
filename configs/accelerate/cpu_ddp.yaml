# Two-process CPU DDP (gloo) smoke test of StyleVLA fine-tuning, no GPU needed:
#   accelerate launch --config_file configs/accelerate/cpu_ddp.yaml -m stylevla train \
#     --config configs/train/tiny_bev.yaml export_dir=EXPORT_DIR max_steps=3
#
# Why not `accelerate launch --cpu --num_processes 2`: `--cpu` (and distributed_type
# MULTI_CPU) select accelerate's "simple" launcher, which starts ONE python process unless an
# MPI hostfile is given (mpirun), so the run has world_size 1. `distributed_type: MULTI_GPU`
# selects the torchrun launcher, which really starts num_processes processes; on a machine
# without CUDA the trainer (stylevla.train.trainer.training_arguments) then sets
# use_cpu=True / ddp_backend=gloo, so every rank joins one gloo process group. On a machine
# WITH GPUs hide them (CUDA_VISIBLE_DEVICES="") to get the CPU run; `use_cpu` below does not
# reach the torchrun workers. run_info.json records world_size, distributed_type and backend.
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
num_machines: 1
machine_rank: 0
num_processes: 2
gpu_ids: all
mixed_precision: 'no'   # quoted: a bare `no` is YAML false
main_process_port: 0     # 0: a free port (parallel runs do not collide)
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: true
