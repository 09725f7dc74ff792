# cream data check: `python check_data.py dataset=<name> dataset.root=<folder> [dump=N] [dump_split=test]`
defaults:
  - paths: default
  - hydra: default
  - dataset: nyu # the dataset to check; every dataset.* key of conf/dataset/<name>.yaml applies
  - _self_ # last: the hydra run folder below replaces the training one

task_name: check_data # top folder under logs/
splits: [train, val, test] # the splits to report
stats_frames: 50 # frames per split (evenly spread) read for the depth statistics and corrupt-file check
preview: 4 # frames per split in preview_<split>.png (RGB | depth, jet, 0 .. dataset.max_depth)
dump: null # N: also write sample N of dump_split as sample_N_rgb.png and sample_N_depth.npy (metres, native)
dump_split: test # the split dump= indexes

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${dataset.name}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${dataset.name}
