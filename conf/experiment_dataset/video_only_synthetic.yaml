# experiment=video_only on the synthetic world: experiment=few_labels' world (the same scenes, size and batch;
# conf/experiment_dataset/few_labels_synthetic.yaml), so its R rows and its teacher are those of few_labels.
height: 48
width: 64
batch_size: 12
frames_per_scene: 12
scenes: {train: 100, pool: 300, val: 10, test: 10}
labelled_fraction: 0.05
