"""Plots (matplotlib, headless). One module per stage: ``paths`` (global plans), ``episode``
(simulated runs)."""
