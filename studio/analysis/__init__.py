"""Board evaluation: noise (PSD density, Allan deviation), timing health and datasheet checks of a session.

The core is pure functions on numpy arrays (`noise_figures`, `allan_deviation`, `timing_health`), so the
web view can run them on its ring buffers; `evaluate(SessionArrays)` combines them for `studio noise`
and `studio report`. Plots (`studio.analysis.plots`) import matplotlib lazily and only when drawn.
"""

from studio.analysis.allan import AllanFigures as AllanFigures
from studio.analysis.allan import AllanParams as AllanParams
from studio.analysis.allan import allan_deviation as allan_deviation
from studio.analysis.allan import allan_figures as allan_figures
from studio.analysis.allan import tau_grid as tau_grid
from studio.analysis.datasheets import PARTS as PARTS
from studio.analysis.datasheets import Check as Check
from studio.analysis.datasheets import DatasheetFigure as DatasheetFigure
from studio.analysis.datasheets import compare as compare
from studio.analysis.datasheets import parse_datasheet_items as parse_datasheet_items
from studio.analysis.datasheets import part_figures as part_figures
from studio.analysis.noise import AxisNoise as AxisNoise
from studio.analysis.noise import NoiseParams as NoiseParams
from studio.analysis.noise import SensorNoise as SensorNoise
from studio.analysis.noise import noise_density as noise_density
from studio.analysis.noise import noise_figures as noise_figures
from studio.analysis.noise import psd_welch as psd_welch
from studio.analysis.noise import sensor_noise as sensor_noise
from studio.analysis.session import BoardEvaluation as BoardEvaluation
from studio.analysis.session import SessionArrays as SessionArrays
from studio.analysis.session import evaluate as evaluate
from studio.analysis.timing import PeriodHistogram as PeriodHistogram
from studio.analysis.timing import TimingHealth as TimingHealth
from studio.analysis.timing import TimingParams as TimingParams
from studio.analysis.timing import clock_drift_ppm as clock_drift_ppm
from studio.analysis.timing import timing_health as timing_health
from studio.analysis.allan_confidence import AllanConfidence as AllanConfidence
from studio.analysis.allan_confidence import ConfidenceParams as ConfidenceParams
from studio.analysis.allan_confidence import allan_confidence as allan_confidence
from studio.analysis.span import SpanEvaluation as SpanEvaluation
from studio.analysis.span import evaluate_still_span as evaluate_still_span
from studio.analysis.still import StillParams as StillParams
from studio.analysis.still import StillSpan as StillSpan
from studio.analysis.still import still_span as still_span
