"""The public path of :class:`~gabril_bench.training_view.TrainingView`, the stable view of the training data
that :meth:`gabril_bench.method.Method.prepare` receives (docs/plugins.md); plugins import it from here."""

from ..training_view import TrainingView

__all__ = ["TrainingView"]
