"""The closed loop: the true plant with its mismatch, and the loop as one symbolic object."""
