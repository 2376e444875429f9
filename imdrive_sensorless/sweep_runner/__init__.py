"""Sweeps over parameters, scenarios, estimators and seeds: backends, results, reports."""
