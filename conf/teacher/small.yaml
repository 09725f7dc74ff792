# A small bottleneck teacher that trains on the CPU in minutes (the synthetic default).
arch: teacher
name: small # names the teacher file: ${paths.teacher_dir}/<dataset>/<experiment>/<name>-seed<seed>.pt
layers: [1, 1, 1, 1] # bottleneck blocks per ResNet stage
width: 16 # base channels (64 in ResNet-50)
encoder_weights: null # optional local torchvision-format ResNet state_dict (.pth), never downloaded
checkpoint: ${paths.teacher_dir}/${dataset.name}/${experiment_name}/${.name}-seed${seed}.pt # written by regime=teacher, read by t/tr/t_tr (keyed by experiment and seed)
cache: false # true: the teacher's 64-channel tensors of the training split computed once, on disk (logs/teachers/cache), for every student's tensor stage
wait_min: 0 # minutes a student waits for the teacher file to appear (SLURM sweeps); 0: stop at once
