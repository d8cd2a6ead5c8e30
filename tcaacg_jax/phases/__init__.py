"""The continuous phases of a step, one module each: their vector fields and leg loads."""
