# Multi-GPU (and multi-node with num_nodes) data parallel; BatchNorm statistics synchronised.
accelerator: gpu
devices: 2 # GPUs per node
num_nodes: 1
strategy: ddp_find_unused_parameters_true # the solver is unused in tensor stages
sync_batchnorm: true
precision: 16-mixed
log_every_n_steps: 20
num_sanity_val_steps: 0
benchmark: true
