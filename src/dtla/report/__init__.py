"""Rendering the paper's tables and figures from ``reports/results.csv`` and metrics files only."""
