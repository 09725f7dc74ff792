# experiment=ablation_slurm on the synthetic world: the ablation's 160x120 frames and batch 12 (docs/training.md, the ablation's Table II),
# not the main job's 96x72 frames and batch 6 (conf/dataset/synthetic.yaml: 5 minutes on a 2-core CPU).
height: 120
width: 160
batch_size: 12
