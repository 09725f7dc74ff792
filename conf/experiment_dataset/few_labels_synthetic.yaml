# experiment=few_labels on the synthetic world: the students. 100 training scenes, of which the first 5 % keep
# their depth; the teacher's own 300-scene pool (other rooms, disjoint from every other split); the same held-out
# val and test scenes for all. 64x48 and batch 12 keep the whole experiment within 90 minutes on a 2-core CPU.
height: 48
width: 64
batch_size: 12
frames_per_scene: 12
scenes: {train: 100, pool: 300, val: 10, test: 10}
labelled_fraction: 0.05
