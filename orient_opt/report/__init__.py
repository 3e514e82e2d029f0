"""orient_opt.report — self-contained HTML plan / collision report and JSON twin (issue 6).

:func:`write_report` ``(plan_data, path, part_mesh=None, tool=None, worst_poses=None)``
-> :class:`ReportPaths`.  matplotlib is imported only when a report is written.
View headless: ``chromium --headless --no-sandbox --disable-gpu --dump-dom report.html``.
"""

from .html import ReportPaths, finite_differences, report_data, write_report

__all__ = ["write_report", "ReportPaths", "report_data", "finite_differences"]
