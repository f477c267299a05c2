"""The optimizer's stopping message in words (SciPy's termination messages, read for a user).

SciPy says why an optimizer stopped in its own vocabulary (`` `xtol` termination condition is
satisfied.``); vbisi's optimizers put their strategy in front (``robust (2 runs): ...``,
``best of 4 starts: ...``) and notes after it (``...; residual-weighted refit 2``).
:func:`in_words` turns the SciPy part into what it means and keeps vbisi's words; a message it
does not know is returned unchanged (and one already in words too: it may be applied twice).
"""

from __future__ import annotations

__all__ = ["SCIPY_REASONS", "in_words"]

#: SciPy's termination messages (``least_squares``, ``minimize(method="Nelder-Mead")``,
#: ``differential_evolution``) and what they mean, as the reason an optimizer stopped.
SCIPY_REASONS: dict[str, str] = {
    "`xtol` termination condition is satisfied.": "the step became smaller than the tolerance",
    "`ftol` termination condition is satisfied.": "the cost changed by less than the tolerance",
    "`gtol` termination condition is satisfied.": "the gradient became smaller than the tolerance",
    "Both `ftol` and `xtol` termination conditions are satisfied.": (
        "the step and the change of the cost both became smaller than the tolerance"
    ),
    "The maximum number of function evaluations is exceeded.": (
        "the evaluation budget was spent before the tolerances were met"
    ),
    "Maximum number of function evaluations has been exceeded.": (
        "the evaluation budget was spent before the tolerances were met"
    ),
    "Maximum number of iterations has been exceeded.": (
        "the iteration limit was reached before the tolerances were met"
    ),
    "Optimization terminated successfully.": "the tolerances were met",
    "`callback` function requested stop early by returning True": "stopped by the caller's callback",
    "`callback` raised `StopIteration`.": "stopped by the caller's callback",
}


def in_words(message: str) -> str:
    """An optimizer's message with SciPy's reason in words.

    Parameters
    ----------
    message : str
        ``IdentificationResult.message``: SciPy's message, optionally after vbisi's strategy and
        a colon.

    Returns
    -------
    str
        ``"<strategy> stopped: <reason>"`` (``"stopped: <reason>"`` without a strategy) where
        the SciPy part is known; ``message`` unchanged otherwise. vbisi's notes after the SciPy
        part (``"...; residual-weighted refit 2"``) are kept, each after ``"; "``.

    Examples
    --------
    >>> in_words("robust (2 runs): `xtol` termination condition is satisfied.")
    'robust (2 runs) stopped: the step became smaller than the tolerance'
    >>> in_words("`ftol` termination condition is satisfied.; multistart is not available for a joint fit")
    'stopped: the cost changed by less than the tolerance; multistart is not available for a joint fit'
    """
    return "; ".join(_part_in_words(part) for part in str(message).split("; "))


def _part_in_words(part: str) -> str:
    text = part.strip()
    for raw, reason in SCIPY_REASONS.items():
        if text.endswith(raw):
            head = text[: -len(raw)].rstrip().rstrip(":").rstrip()
            return f"{head} stopped: {reason}" if head else f"stopped: {reason}"
    return part
