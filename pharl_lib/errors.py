"""The base of the project's own errors: a message that says what is wrong (naming the file, field or
stage) and what to do. The command line prints such an error as one line and exits 2; any other
exception is a bug and keeps its traceback."""


class PharlError(Exception):
    """A project error; subclasses also derive from the builtin error they refine (ValueError, ...)."""
