"""Figures and reports. Plot functions take results and return figures; they never show.

Every figure of the package is drawn here (the experiments and the line compute data only).
"""

from gluedose.report._competitors import plot_convergence
from gluedose.report._html import png_bytes
from gluedose.report._identification import plot_identification
from gluedose.report._line import plot_line_comparison, write_line_figures
from gluedose.report._plots import plot_comparison, plot_result, plot_robustness, save
from gluedose.report._reproduce_figures import reproduce_figures
from gluedose.report._reproduce_report import build_report

__all__ = [
    "build_report",
    "plot_comparison",
    "plot_convergence",
    "plot_identification",
    "plot_line_comparison",
    "plot_result",
    "plot_robustness",
    "png_bytes",
    "reproduce_figures",
    "save",
    "write_line_figures",
]
