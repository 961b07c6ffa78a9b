"""The mission file: YAML (with GeoJSON beside it) to a validated, frozen Mission.

The only place that reads mission files, and the only user of yaml and pydantic.
"""

from bee_gcs.mission_file.load import load_mission

__all__ = ["load_mission"]
