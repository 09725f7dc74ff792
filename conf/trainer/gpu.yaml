# One GPU with fp16 autocast.
accelerator: gpu
devices: 1
precision: 16-mixed
log_every_n_steps: 20
num_sanity_val_steps: 0
benchmark: true
