"""Every test sequence by name, with its description and parameter schema (GET /api/sequences)."""

from __future__ import annotations

from .base import ParamsInvalid, Sequence, SequenceParams, validate_params
from .baseline import Baseline
from .encoder_initialization import EncoderInitialization
from .field_of_motion import FieldOfMotion
from .kinematic_calibration import KinematicCalibration
from .servo_steady_state import ServoSteadyState
from .single_jacobian import SingleJacobian
from .spatial_update import SpatialUpdate
from .tracker_noise import TrackerNoise

SEQUENCES: dict[str, type[Sequence]] = {cls.name: cls for cls in (
    TrackerNoise, ServoSteadyState, Baseline, EncoderInitialization,
    FieldOfMotion, SingleJacobian, SpatialUpdate, KinematicCalibration)}


class UnknownSequence(LookupError):
    def __init__(self, name: str):
        self.name = name
        super().__init__(f"unknown sequence {name!r}; the sequences are: {', '.join(SEQUENCES)}")


def get_sequence(name: str) -> Sequence:
    cls = SEQUENCES.get(name)
    if cls is None:
        raise UnknownSequence(name)
    return cls()


def describe_all() -> list[dict]:
    """Name, title, thesis section, description and parameter JSON schema of every sequence."""
    return [cls.describe() for cls in SEQUENCES.values()]


def parse_params(name: str, values: dict | None) -> SequenceParams:
    """Validate parameters for sequence `name`; UnknownSequence or ParamsInvalid (naming the field)."""
    return validate_params(get_sequence(name).Params, values)


__all__ = ["SEQUENCES", "UnknownSequence", "ParamsInvalid", "get_sequence", "describe_all", "parse_params"]
