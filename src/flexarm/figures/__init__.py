"""One plotting function per figure of the paper. Never imported by the science code."""

from .pendulum import figure2, pendulum_free_decay

__all__ = ["figure2", "pendulum_free_decay"]
