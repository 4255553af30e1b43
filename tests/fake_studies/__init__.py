"""Fake studies for the report / CLI tests (point the registry here with
``package="tests.fake_studies"`` or ``WORKBENCH_STUDIES_PACKAGE=tests.fake_studies``)."""
