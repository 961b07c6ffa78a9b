"""Reports: plots (`plots`), placements GeoJSON and tracks CSV (`files`), index.html (`page`)."""

from bee_gcs.report.files import Track, placements_geojson, write_placements, write_tracks_csv
from bee_gcs.report.page import write_index
from bee_gcs.report.plots import (
    IMAGE_SUFFIXES,
    TRACKS_CAPTION,
    plot_coverage,
    plot_heatmap,
    plot_tracks,
    posterior_path,
    write_coverage_plot,
    write_heatmap,
    write_posterior,
    write_tracks_plot,
)

__all__ = [
    "IMAGE_SUFFIXES",
    "TRACKS_CAPTION",
    "Track",
    "placements_geojson",
    "plot_coverage",
    "plot_heatmap",
    "plot_tracks",
    "posterior_path",
    "write_coverage_plot",
    "write_heatmap",
    "write_index",
    "write_placements",
    "write_posterior",
    "write_tracks_csv",
    "write_tracks_plot",
]
