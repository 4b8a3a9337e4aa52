# Single-node multi-GPU DDP for StyleVLA fine-tuning:
#   accelerate launch --config_file configs/accelerate/ddp.yaml -m stylevla train --config CFG
# Set num_processes to the number of GPUs (or pass --num_processes N). For a CPU smoke test
# use configs/accelerate/cpu_ddp.yaml (two gloo processes); `--cpu --num_processes 2` does NOT
# work: accelerate's --cpu launcher starts a single process unless it is given an MPI hostfile.
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
num_machines: 1
machine_rank: 0
num_processes: 2
gpu_ids: all
mixed_precision: bf16
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: false
