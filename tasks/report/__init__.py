"""Static HTML report of an environment: metrics, training curves, latent space, sample
retrievals, the top-down map and data quality."""

from tasks.report.render import Report, build_report, write_report

__all__ = ["Report", "build_report", "write_report"]
