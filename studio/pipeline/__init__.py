"""The live pipeline: the one place with threads (`Pipeline`), and the values it hands the web layer.

Split by job: `core` (the threads and their lifecycle), `reader` (the link, the backlog, fusing each
item), `estimators` (the estimator bank), `windows` (the chart and angle windows, the meters),
`snapshot` (what the page reads), `recorder` (recording), `replay` (replay control), `calibration_control`
(the calibration session and its live check), `command_table` (a typed command per name, and their
titles), `listeners`, `notices` and `params`. The names below are the package's public ones.
"""

from studio.pipeline.command_table import (COMMAND_TITLES, COMMAND_TYPES, EXPECTED_ERRORS, Command, TypedCommand,
                                           command_title, typed_command)
from studio.pipeline.core import Pipeline, stop_all
from studio.pipeline.estimators import BOARD_FUSION, RELOCK_HARD_IRON_UT
from studio.pipeline.listeners import Listener, listener_label
from studio.pipeline.notices import NOTICES_KEPT, Notice
from studio.pipeline.params import PipelineParams
from studio.pipeline.recorder import (MARKER_MAX_CHARS, NOTE_MAX_CHARS, RECORD_STOP_WAIT_S, RecordingListener,
                                      RecordingView, recording_path)
from studio.pipeline.snapshot import PoseSnapshot, StudioSnapshot
from studio.pipeline.windows import (ANGLE_HISTORY_ALGORITHMS, ANGLE_HISTORY_COLUMNS, CHART_COLUMNS, CHART_INDEX,
                                     angle_history_index, chart_offset_s)

__all__ = [
    "ANGLE_HISTORY_ALGORITHMS", "ANGLE_HISTORY_COLUMNS", "BOARD_FUSION", "CHART_COLUMNS", "CHART_INDEX",
    "COMMAND_TITLES", "COMMAND_TYPES", "Command", "EXPECTED_ERRORS", "Listener", "MARKER_MAX_CHARS",
    "NOTE_MAX_CHARS", "NOTICES_KEPT", "Notice", "Pipeline", "PipelineParams", "PoseSnapshot",
    "RECORD_STOP_WAIT_S", "RELOCK_HARD_IRON_UT", "RecordingListener", "RecordingView", "StudioSnapshot",
    "TypedCommand", "angle_history_index", "chart_offset_s", "command_title", "listener_label",
    "recording_path", "stop_all", "typed_command",
]
