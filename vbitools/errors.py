"""The exception family of vbitools: user mistakes as opposed to bugs.

Every error that a user can cause by what they ask for -- a bad value, a
scenario key, an unreadable data file, an output path that cannot be written
-- is a :class:`VbitoolsError`.  It subclasses :class:`ValueError`, so code
that catches ``ValueError`` keeps working, and its message names the file,
the field, the value and the unit or the allowed values, on one line.

The ``vbitools`` command prints a :class:`VbitoolsError` as one line on
stderr and exits with status 2.  Anything else that escapes -- an
``IndexError``, a ``LinAlgError`` raised inside NumPy -- is a bug in
vbitools: the command shows the traceback and exits with status 1, so it can
be reported.

.. code-block:: text

    ValueError
     └── VbitoolsError
          ├── ParameterError       a parameter value (field, value, unit)
          ├── ScenarioError        a scenario file, section, key or --set override
          ├── DataFileError        an input file: missing, empty, truncated, corrupt, wrong format
          ├── OutputPathError      an output path: folder missing or read-only, symlink, clash
          ├── MismatchError        inputs that do not belong together (simulation file vs scenario)
          ├── ResourceLimitError   a request beyond the available memory
          ├── ObservabilityError   a sensor set that cannot determine the contact-point accelerations
          ├── EstimationError      an estimator that cannot run on this model, record and settings
          └── DivergenceError      an estimate that overflowed (not finite)
"""

from __future__ import annotations

__all__ = [
    "VbitoolsError",
    "ParameterError",
    "ScenarioError",
    "DataFileError",
    "OutputPathError",
    "MismatchError",
    "ResourceLimitError",
    "ObservabilityError",
    "EstimationError",
    "DivergenceError",
]


class VbitoolsError(ValueError):
    """A user mistake: the message names the file, field, value and unit, on one line."""


class ParameterError(VbitoolsError):
    """A parameter value is out of range, of the wrong type or not finite."""


class ScenarioError(VbitoolsError):
    """A scenario file or ``--set`` override is invalid; the message names the key."""


class DataFileError(VbitoolsError):
    """An input file (recording, simulation, road) is missing, empty, truncated, corrupt or of the wrong kind."""


class OutputPathError(VbitoolsError):
    """An output path cannot or must not be written (missing or read-only folder, symlink, clash with an input)."""


class MismatchError(VbitoolsError):
    """Inputs that must describe the same experiment do not (e.g. a simulation file and its scenario)."""


class ResourceLimitError(VbitoolsError):
    """A request needs more memory than the machine has (e.g. a bridge mesh far too fine)."""


class ObservabilityError(VbitoolsError):
    """The measured channels cannot determine the unknown inputs (the augmented system is not observable)."""


class EstimationError(VbitoolsError):
    """An estimator cannot run on this model, record and settings.

    A condition of the method fails (a rank or detectability condition, too
    few samples), or every candidate of an automatic search failed; the
    message says what to change (more channels, explicit settings).
    """


class DivergenceError(VbitoolsError):
    """An estimator's estimate is not finite: it diverged on this model, record and settings."""
