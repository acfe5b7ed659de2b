"""Errors of the recording subpackage: one clear message each, no traceback needed."""


class BagError(Exception):
    """A bag cannot be written or read; the message says what and where."""


class BagExistsError(BagError):
    """The writer refuses to overwrite an existing bag."""


class MissingTopicError(BagError):
    """A topic the caller needs is not in the bag."""
