"""Algorithms: propose policy parameters from the data so far (random, grid, BO, VBO, RSSGD, ...)."""
