"""Test suite of the DMPC Workbench (a package so tests can import tests.fake_studies)."""
