"""The user-facing jobs behind the CLI: sweep, tune, report, validity, bench, calibration, refine, data."""
