"""Figures and reports. Plot functions take results and an optional Axes; they never show."""

from gluedose.report._plots import plot_comparison, plot_result

__all__ = ["plot_comparison", "plot_result"]
