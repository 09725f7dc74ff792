# Two CPU processes (spawned, gloo): exercises the distributed code paths without GPUs.
accelerator: cpu
devices: 2
strategy: ddp_spawn_find_unused_parameters_true
sync_batchnorm: false # SyncBatchNorm needs GPUs; trainer=ddp turns it on
precision: 32-true
log_every_n_steps: 10
num_sanity_val_steps: 0
