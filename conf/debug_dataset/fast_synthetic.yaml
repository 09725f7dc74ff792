# debug=fast on the synthetic world: a tiny world (real datasets keep their files; limit them with dataset keys).
frames_per_scene: 6
scenes: {train: 2, val: 1, test: 1}
