"""Solvers of the optimal pass: indirect (shooting, multiple shooting, collocation, continuation)
and direct (collocation NLP); all return one :class:`~aeroassist.solvers.result.Solution`."""

from .result import MESSAGES, Solution, SolveError, Status

__all__ = ["MESSAGES", "Solution", "SolveError", "Status"]
