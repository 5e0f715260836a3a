"""Error hierarchy.

Every error raised on purpose by wovenscan derives from :class:`WovenscanError`.
Messages name the file or parameter and the problem (and, where it helps, what to do).
The CLI prints ``str(error)`` as one line on stderr and exits with code 2.
"""

from __future__ import annotations


class WovenscanError(Exception):
    """Base class of every wovenscan error."""


class InputError(WovenscanError, ValueError):
    """A parameter or array passed to a public function is invalid."""


class UnitError(InputError):
    """An unknown or inconsistent length unit."""


class ScanIOError(WovenscanError):
    """A scan file cannot be read or written (missing, empty, truncated, malformed)."""


class FormatError(ScanIOError):
    """Unknown file extension / format, or content that does not match it."""


class ManifestError(WovenscanError):
    """A scene manifest (``scene.toml``) is missing, malformed or inconsistent."""


class GeometryError(WovenscanError):
    """A corner, ribbon layout, mesh or assembly cannot be built."""


class CompatibilityError(GeometryError):
    """Patch side lengths violate the edge-length compatibility condition."""


class SolverError(WovenscanError):
    """The bar-and-hinge model or solver was given an invalid problem."""


class ConvergenceError(SolverError):
    """A nonlinear solve did not converge (raised only where a caller asks for it)."""


class RegistrationError(WovenscanError):
    """A scan could not be registered to its reference with the required quality."""


class DeviationError(WovenscanError):
    """Deviation between a reference and a scan cannot be computed."""


class CurvatureError(WovenscanError):
    """Curvature or damage metrics cannot be computed (or would be meaningless)."""


class RegressionError(WovenscanError):
    """A regression baseline or result file is malformed."""


class PipelineError(WovenscanError):
    """A scene pipeline stage failed; the message names the stage."""


class ForceDisplacementError(WovenscanError):
    """A force–displacement record (test machine CSV) is missing, malformed or unusable."""


def one_line(exc: BaseException, *, with_type: bool = False) -> str:
    """The message of ``exc`` on one line (whitespace runs collapsed), for stderr and logs.

    An empty message gives the exception's type name. ``with_type``: errors that are not
    :class:`WovenscanError` (a bug, or a library's own error) are prefixed with their type
    name, which their message alone often does not say (``KeyError: 'x'``).
    """
    msg = " ".join(str(exc).split())
    if not msg:
        return type(exc).__name__
    if with_type and not isinstance(exc, WovenscanError):
        return f"{type(exc).__name__}: {msg}"
    return msg
