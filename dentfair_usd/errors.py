"""The package's exceptions that carry the file, prim and frame they concern: bad input
(:class:`DentFairInputError`) and a run that failed for a reason outside the input
(:class:`DentFairRunError`)."""

from __future__ import annotations

__all__ = ["DentFairInputError", "DentFairRunError"]


class _Located(Exception):
    """An error with the file, prim and frame it concerns, printed before its message.

    Parameters
    ----------
    message : str
        What is wrong.
    file, prim, frame : optional
        Where: the file (layer or stage path), the prim path and the time code, as apply.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        prim: str | None = None,
        frame: float | None = None,
    ) -> None:
        self.message = message
        self.file = None if file is None else str(file)
        self.prim = None if prim is None else str(prim)
        self.frame = frame
        super().__init__(message)

    def __reduce__(self):  # picklable across worker processes, keyword fields included
        return (_rebuild, (type(self), self.message, self.file, self.prim, self.frame))

    def __str__(self) -> str:
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.prim is not None:
            where.append(f"prim {self.prim}")
        if self.frame is not None:
            from .frames import format_frame

            where.append("default time" if self.frame != self.frame else
                         f"frame {format_frame(self.frame)}")
        return (": ".join(where) + ": " if where else "") + self.message


class DentFairInputError(_Located):
    """Bad input or usage: the command line exits with status 2 and prints this message."""


class DentFairRunError(_Located):
    """A run stopped by something outside its input (a worker process killed, for memory or
    by a signal): the command line exits with status 1 and prints this message, without a
    traceback; as for bad input, nothing is written."""


def _rebuild(cls: type, message, file, prim, frame) -> _Located:
    return cls(message, file=file, prim=prim, frame=frame)
