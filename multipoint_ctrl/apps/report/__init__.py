"""Reporting in one place: matplotlib figures, HTML report pages and the sweep's analysis (``[report]`` extra)."""
