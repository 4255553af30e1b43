"""Layer 0: errors, argument checks, signals, spectra, affine splits, roots, JSON,
quiet helpers (imports nothing above itself)."""

__version__ = "0.1.0"
