# Reverse Huber (Laina et al.): L1 below c = 0.2 max|residual|, scaled L2 above.
name: berhu
