"""The walker model: parameters, geometry, the phases' vector fields, guards and the impact and liftoff maps (pure jax.numpy)."""
