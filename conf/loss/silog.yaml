# Scale-invariant log loss (Eigen et al.), with BTS's variance weight and scale.
name: silog
lambd: 0.85 # weight of the mean term (variance focus)
scale: 10.0 # output scale, as BTS
