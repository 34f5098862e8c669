"""Rerun recordings (.rrd) of runs: the writer, the default blueprint, the reader, static plots.

A run's entities sit at the root (``/world/...``, ``/attitude/...``); a comparison puts each
run under ``/<controller>/...``.  docs/recordings.md lists every entity, its unit and frame.
"""

from mambo_sim.recording.reader import Column, Inspection, inspect_recording, read_columns
from mambo_sim.recording.tables import recording_tables, write_tables
from mambo_sim.recording.writer import check_writable, default_path, write_camera, write_recording

__all__ = [
    "Column",
    "Inspection",
    "check_writable",
    "default_path",
    "inspect_recording",
    "read_columns",
    "recording_tables",
    "write_camera",
    "write_recording",
    "write_tables",
]
