"""The application over the library: review, compare, report, cli, parallel, progress
(PLANT.toml in, JSON / HTML / text out)."""
