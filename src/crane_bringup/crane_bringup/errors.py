"""The error of a node graph that cannot run a move: the message says what failed."""


class GraphError(RuntimeError):
    """The graph could not run the move; the message says what failed."""
