"""mavkin service: sources, ingestion, per-vehicle pipelines and their outlets."""

__version__ = "0.1.0"
