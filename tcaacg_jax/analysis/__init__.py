"""Analyses built on the Poincare map: gaits, attractors, sensitivities, basins, fronts, continuation, optimisation and the atlas."""
