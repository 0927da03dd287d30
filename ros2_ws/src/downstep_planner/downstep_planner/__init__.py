"""Human-derived CoM and GRF reference surfaces, H-LIP stepping and downstep handling for Cassie."""
