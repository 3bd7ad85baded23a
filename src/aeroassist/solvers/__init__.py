"""Solvers of the optimal pass: indirect (shooting, multiple shooting, collocation, continuation)
and direct (collocation NLP); all return one :class:`~aeroassist.solvers.result.Solution`."""

# The names below are imported on first use (PEP 562, as in ``aeroassist/__init__.py``), so that
# importing one submodule (``aeroassist.solvers.result`` for the Solution type: the study's
# figure workers unpickle solutions and draw them) does not import every solver and CasADi.
_LAZY = {
    **dict.fromkeys(("METHODS", "Auto", "automatic_guess", "solve"), "api"),
    **dict.fromkeys(("Collocation", "solve_collocation"), "collocation"),
    **dict.fromkeys(("continue_to", "interpolate_problem"), "continuation"),
    **dict.fromkeys(("Engine", "solve_engine"), "engine"),
    **dict.fromkeys(("MultipleShooting", "solve_multiple_shooting"), "multiple_shooting"),
    **dict.fromkeys(("MESSAGES", "Solution", "SolveError", "SolverError", "Status"), "result"),
    **dict.fromkeys(("Shooting", "solve_shooting"), "shooting"),
}

__all__ = [
    "MESSAGES",
    "METHODS",
    "Auto",
    "Collocation",
    "Engine",
    "MultipleShooting",
    "Shooting",
    "Solution",
    "SolveError",
    "SolverError",
    "Status",
    "automatic_guess",
    "continue_to",
    "interpolate_problem",
    "solve",
    "solve_collocation",
    "solve_engine",
    "solve_multiple_shooting",
    "solve_shooting",
]

from .._lazy import lazy_exports  # noqa: E402 (after the tables it reads)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
