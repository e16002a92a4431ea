"""The system identification's one error type."""


class SysidError(ValueError):
    """A sysid option or scenario is unusable; the message says which and why."""
