# Training augmentation of the real datasets (dataset.augment.*); evaluation transforms are deterministic.
enabled: true # false: the whole frame is only resized to height x width
scale: [1.0, 1.15] # random zoom before the random crop (K updated; depth stays metric)
rotate_deg: 2.5 # random roll about the principal point, degrees (K and depth unchanged; the pose follows)
brightness: 0.2 # colour jitter factors in [1 - x, 1 + x]
contrast: 0.2
saturation: 0.2
gamma: 0.1
