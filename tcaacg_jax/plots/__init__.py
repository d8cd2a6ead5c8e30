"""Drawing: strides, atlases, fronts, bifurcation diagrams and basins (matplotlib; no backend is chosen here)."""
