# One CPU process; bf16 autocast runs on AVX-512/AMX units (about 4x fp32 for the student).
accelerator: cpu
devices: 1
precision: bf16-mixed
log_every_n_steps: 10
num_sanity_val_steps: 0
deterministic: false
