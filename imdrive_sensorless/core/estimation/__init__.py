"""Flux and speed estimation: descriptor model, robust Kalman filters, speed laws, estimators."""
