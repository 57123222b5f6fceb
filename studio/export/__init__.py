"""Exports of recordings: the studio CSV, the NXP Toolbox CSV and rerun recordings (files and live sessions).

`load_session(path)` decodes a recording once; `export_csv`, `export_nxp_csv` and `export_rrd` write it.
`RerunLiveListener` (studio.export.rerun_live) writes a live pipeline session to rerun. See docs/export.md.
"""

from studio.export.session import (ExportCalibration, ExportError, Session, best_algorithm, calibration_from_json,
                                   load_calibration_file, load_session, usable_algorithms)

__all__ = ["ExportCalibration", "ExportError", "Session", "best_algorithm", "calibration_from_json",
           "load_calibration_file", "load_session", "usable_algorithms"]
