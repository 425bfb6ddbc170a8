"""The one error type ingest raises; every message names the file, topic or field at fault."""

from __future__ import annotations


class IngestError(Exception):
    """A log cannot be ingested (missing topic, corrupt file, timestamps that do not match)."""
