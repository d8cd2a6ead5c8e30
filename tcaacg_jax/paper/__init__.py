"""The paper's sample points and its figure pipeline."""
