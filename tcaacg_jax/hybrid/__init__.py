"""The hybrid step: the ODE solver, event location, stance, the Poincare step and map, walks and strides."""
