"""Ingestion: framed MAVLink (or pre-decoded log records) -> typed SI events per vehicle."""

from mavkin.ingest.ingestor import Ingestor, IngestStats, VehicleClock

__all__ = ["IngestStats", "Ingestor", "VehicleClock"]
