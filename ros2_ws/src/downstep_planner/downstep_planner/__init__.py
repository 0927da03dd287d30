"""Human-derived CoM/GRF reference surfaces, H-LIP stepping and downstep handling for Cassie."""
