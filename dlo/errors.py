"""The two ways a command can fail, and the exit code each one maps to (DESIGN.md, Conventions)."""


class DloError(Exception):
    """A failure the user can act on: reported as one line, never as a traceback."""

    exit_code = 1


class InputError(DloError):
    """Bad input: a missing or corrupt file, a wrong schema, an impossible option value."""

    exit_code = 2


class ActionError(DloError):
    """A well-formed request that could not be carried out (nothing grasped, unreachable pose)."""

    exit_code = 1


class DryRun(DloError):
    """A real-cell stage run without --execute reached a step that needs a reading of the world
    after motions it only printed: it stops there and writes nothing."""

    exit_code = 3
