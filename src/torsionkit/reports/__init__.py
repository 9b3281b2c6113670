"""Figures and design-review reports, built from result objects only."""
