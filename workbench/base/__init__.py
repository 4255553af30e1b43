"""Layer 0: errors, signals, spectra, affine splits, roots, quiet helpers."""
