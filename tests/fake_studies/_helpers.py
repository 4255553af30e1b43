"""A helper module without ID: the registry must ignore it."""

SCALE = 2.0
