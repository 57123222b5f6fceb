"""The simulated board: ground-truth motion, a realistic sensor model, and emulators for every dialect."""

from studio.simulator.board import PROFILES as PROFILES
from studio.simulator.board import BoardParams as BoardParams
from studio.simulator.board import SimBoard as SimBoard
from studio.simulator.reading import SensorScales as SensorScales
from studio.simulator.reading import SimReading as SimReading
from studio.simulator.sensors import SensorModelParams as SensorModelParams
