"""Stability analysis of the sampled force loop (Kovács & Stépán 2002)."""
from ._rehab import TeachingIn, chart

__all__ = ["TeachingIn", "chart"]
