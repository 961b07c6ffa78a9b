"""`bee-gcs sweep`: studies as seeded runs on dask.distributed, into a Parquet table and a report.

`study` reads the study file, `engine` runs it (a LocalCluster or an existing
scheduler, one code path), `table` keeps one row per run, `report` summarises.
"""
