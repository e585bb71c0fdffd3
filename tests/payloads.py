"""A planted pickle for the untrusted-checkpoint tests."""

from __future__ import annotations


class Payload:
    """Unpickling this creates ``marker``: the stand-in for any code a planted pickle runs."""

    def __init__(self, marker) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))
