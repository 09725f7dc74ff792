# One CPU process; bf16 autocast where it is native (AVX512-BF16/AMX: 2.3x fp32), fp32 elsewhere (emulated bf16 is 8x slower).
accelerator: cpu
devices: 1
precision: auto # bf16-mixed where the CPU has native bf16 (AVX512-BF16/AMX, oneDNN's check), else 32-true (cream.device)
log_every_n_steps: 10
num_sanity_val_steps: 0
deterministic: false
