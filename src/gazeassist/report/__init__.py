"""report layer (see DESIGN.md): study results -> PNG plots and report.html."""

from gazeassist.report.html import write_report
from gazeassist.report.plots import (
    plot_gaze_statistics,
    plot_gaze_timeline,
    plot_label_accuracy,
    plot_outcomes,
    plot_top_view,
)

__all__ = [
    "plot_gaze_statistics",
    "plot_gaze_timeline",
    "plot_label_accuracy",
    "plot_outcomes",
    "plot_top_view",
    "write_report",
]
