"""imu_synth's user-facing error: an ``InputError`` that says it came from the IMU library."""

from visynth.base.errors import InputError


class ImuInputError(InputError):
    """Bad IMU input (a preset missing a key, a negative density, a rate below the frame rate...)."""
