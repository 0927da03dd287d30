"""Task-space controller QP (OSQP, 2 kHz) with GRF embedding for Cassie."""
