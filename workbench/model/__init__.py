"""Layer 1: plants, dual models, dead-time state maps."""
