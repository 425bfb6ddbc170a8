"""Measuring the pipeline against the demo world's ground truth."""
