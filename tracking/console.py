"""Text streams that cannot stop the work: stdout / stderr on a terminal that is not UTF-8, or gone.

A study's tables use σ, √, χ² and other non-ASCII signs. On a stream whose encoding cannot hold them
(``PYTHONIOENCODING=ascii``, ``LC_ALL=C`` with ``PYTHONUTF8=0``, a Latin-1 terminal) Python raises
``UnicodeEncodeError`` — a ``ValueError`` — after the work is done. :class:`ConsoleStream` writes such text with
ASCII spellings instead (:data:`FALLBACKS`: ``σ`` → ``sigma``, ``√`` → ``sqrt``, ``χ²`` → ``chi2``) and anything
else the encoding lacks as ``?``, never an error.

A stream that fails (closed, full, a reader that went away) does not raise either: the first error is kept in
:attr:`ConsoleStream.error`, the stream is marked broken and later text is dropped, so the work goes on and every
file it was asked for is written. The CLI reports stdout's error at the end (docs/RELIABILITY.md); stderr's
diagnostics and the progress bar are simply dropped.
"""

from __future__ import annotations

import codecs
import os

__all__ = ["FALLBACKS", "ConsoleStream", "ascii_fallback", "usable"]

FALLBACKS = {
    "χ²": "chi2", "σ²": "sigma^2", "σ": "sigma", "√": "sqrt", "χ": "chi", "²": "^2", "³": "^3", "⁻¹": "^-1",
    "≥": ">=", "≤": "<=", "±": "+/-", "×": "x", "·": "*", "−": "-", "–": "-", "—": "-", "…": "...", "→": "->",
    "←": "<-", "≈": "~", "°": " deg", "Δ": "d", "θ": "theta", "α": "alpha", "β": "beta", "κ": "kappa",
    "μ": "u", "ε": "eps", "λ": "lambda", "ρ": "rho", "φ": "phi", "ψ": "psi", "ω": "omega", "τ": "tau",
}
"""ASCII spellings of the signs the CLI prints, longest first where one is a prefix of another (``χ²`` before
``χ``)."""


def ascii_fallback(text: str) -> str:
    """``text`` with every sign of :data:`FALLBACKS` spelled in ASCII."""
    for sign, spelling in FALLBACKS.items():
        if sign in text:
            text = text.replace(sign, spelling)
    return text


def usable(stream) -> bool:
    """True if ``stream`` can take text: not None, not closed, and its file descriptor (if it has one) open.

    ``2>&-`` leaves ``sys.stderr`` None; a stream may also be closed or have a descriptor closed under it.
    """
    if stream is None or getattr(stream, "closed", False) or not hasattr(stream, "write"):
        return False
    if isinstance(stream, ConsoleStream):
        return not stream.broken and usable(stream.stream)
    try:
        fd = stream.fileno()
    except (OSError, ValueError, AttributeError):
        return True                 # an in-memory stream (StringIO, pytest's capture) has no descriptor
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


def _encodable(text: str, encoding: str | None, errors: str | None) -> str:
    """``text`` reduced to what ``encoding`` holds: ASCII spellings first, then ``?`` for the rest."""
    text = ascii_fallback(text)
    enc = encoding or "ascii"
    try:
        codecs.lookup(enc)
    except LookupError:
        enc = "ascii"
    keep = errors if errors in ("surrogateescape", "backslashreplace", "xmlcharrefreplace") else "replace"
    try:
        return text.encode(enc, keep).decode(enc, "replace")
    except UnicodeError:
        return text.encode("ascii", "replace").decode("ascii")


class ConsoleStream:
    """A text stream (``sys.stdout``, ``sys.stderr``) whose writes never fail (module docstring).

    Parameters
    ----------
    stream : text stream or None
        The stream written to (None: every write is dropped).

    Attributes
    ----------
    error : OSError or ValueError or None
        The first failure of a write or flush (then :attr:`broken`).
    broken : bool
        Writes are dropped.

    Everything else (``fileno``, ``isatty``, ``encoding``, ``buffer``) is the wrapped stream's.
    """

    def __init__(self, stream):
        self.stream = stream
        self.error = None
        self.broken = stream is None

    def _fail(self, exc) -> None:
        self.broken = True
        if self.error is None:
            self.error = exc

    def write(self, text: str) -> int:
        if self.broken:
            return len(text)
        try:
            try:
                return self.stream.write(text)
            except UnicodeEncodeError:
                # TextIOWrapper encodes before it buffers: nothing of ``text`` has been written yet
                self.stream.write(_encodable(text, getattr(self.stream, "encoding", None),
                                             getattr(self.stream, "errors", None)))
                return len(text)
        except (OSError, ValueError, AttributeError) as exc:
            self._fail(exc)
            return len(text)

    def flush(self) -> None:
        if self.broken:
            return
        try:
            self.stream.flush()
        except (OSError, ValueError, AttributeError) as exc:
            self._fail(exc)

    def __getattr__(self, name):
        return getattr(self.stream, name)
