"""Exceptions that mean "the user asked for something that cannot be done".

The CLI prints their message as one line (``hctsweep: error: ...``) and exits with status 2;
anything else is a bug and keeps its traceback.
"""


class UserError(Exception):
    """Base of the errors reported to the user without a traceback."""


class SimulationError(UserError):
    """A run stopped because a guard tripped or an iteration did not converge."""
