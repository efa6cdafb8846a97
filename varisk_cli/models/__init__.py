"""Cost-distribution models (GP, VHGP). numpy/scipy(/nlopt via optim) only."""
