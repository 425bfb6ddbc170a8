"""Warehouse I/O: atomic Parquet partitions, fingerprints, the DuckDB catalog."""
