"""gabril-bench: a benchmark suite for gaze-regularised imitation learning.

Importing this package is cheap on purpose: it never imports torch, gymnasium or ale-py,
and it does not read plugin entry points. Heavy parts load on first use.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
