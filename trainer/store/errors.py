"""Why the store refuses a request, as domain exceptions: the server maps each class to an HTTP status in one
handler, so no status code lives in the trainer."""

from __future__ import annotations


class StoreError(Exception):
    """A request the store cannot honour; ``message`` says why in words the annotator or researcher can act on."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFound(StoreError):
    """The query, or the answer asked about, does not exist."""


class Forbidden(StoreError):
    """The request touches an answer that belongs to someone else."""


class Conflict(StoreError):
    """The query's state forbids it: answered differently already, not leased to the caller, or its batch closed."""


class InvalidInput(StoreError):
    """A value no query could accept: an empty or overlong annotator name, an unknown choice."""
