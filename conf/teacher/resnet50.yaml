# The large teacher: ResNet-50 bottleneck encoder with an up-projection decoder (for real datasets, on a GPU).
arch: teacher
name: resnet50
layers: [3, 4, 6, 3]
width: 64
encoder_weights: null # e.g. /models/resnet50-0676ba61.pth (torchvision format, local file)
checkpoint: ${paths.teacher_dir}/${dataset.name}/${experiment_name}/${.name}-seed${seed}.pt # written by regime=teacher, read by t/tr/t_tr (keyed by experiment and seed)
cache: false # true: the teacher's 64-channel tensors of the training split computed once, on disk (logs/teachers/cache), for every student's tensor stage
wait_min: 0 # minutes a student waits for the teacher file to appear (SLURM sweeps); 0: stop at once
