"""Stability analysis of sampled force loops (Kovács & Stépán 2002 and beyond)."""
from ._rehab import TeachingIn, certify, chart, sampled_loop

__all__ = ["TeachingIn", "chart", "sampled_loop", "certify"]
