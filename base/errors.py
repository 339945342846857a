"""The one user-facing error type of visynth.

An ``InputError`` means the user gave something we cannot use (a missing or corrupt file, an impossible
setting). The ``visynth`` command prints its message, with no traceback, and exits with status 2. Every
package raises this type (or a subclass of it, such as ``imu_synth.errors.ImuInputError``).
"""


class InputError(ValueError):
    """Bad user input: the message names the file or setting and what was expected."""
