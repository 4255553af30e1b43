"""Layer 5: closed-loop simulation of the unconstrained dual-model MPC."""
