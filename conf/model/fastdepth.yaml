# FastDepth (Wofk et al., ICRA 2019), a peer of Table I: MobileNet encoder, NNConv5 decoder (5x5 depthwise +
# pointwise, nearest-neighbour 2x upsampling, additive skips); 3.96 M parameters, 0.74 GMACs at 224x224.
arch: fastdepth
name: fastdepth
adapter: auto # the learnt 1x1 adapter 32 -> 64 channels that T and TR need (FitNets' regressor); auto: on for
  # the regimes that match the teacher's tensor or transplant its solver (t, tr, t_tr), off otherwise
widths: null # the 15 prunable widths (first conv, 13 MobileNet pointwise outputs, decoder stage 0); a pruned
  # FastDepth's (prune.py); null: the paper's [32, 64, 128, 128, 256, 256, 512 x 6, 1024, 1024, 512]
