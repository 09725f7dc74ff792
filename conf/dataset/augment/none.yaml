# No training augmentation: each frame is only resized to height x width.
enabled: false # the other keys are ignored
scale: [1.0, 1.0]
rotate_deg: 0.0
brightness: 0.0
contrast: 0.0
saturation: 0.0
gamma: 0.0
