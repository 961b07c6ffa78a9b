"""bee-gcs: a ground-control station for UAV swarms placing sensors at ecological hotspots."""

__version__ = "0.1.0"
