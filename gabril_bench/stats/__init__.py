"""Aggregate statistics over tasks, with the training seed as the unit of replication.

Light package module (numpy/scipy/pandas are imported by the submodules only).

* :mod:`.bootstrap`: the estimators (mean, median, IQM, optimality gap of per-seed normalised scores),
  stratified bootstrap confidence intervals over seeds within tasks, probability of improvement and
  performance profiles. Plain numpy/scipy; the definitions follow Agarwal et al. (2021, "Deep RL at the
  edge of the statistical precipice", the rliable library) and are cross-checked against rliable in the
  optional ``tox -e rliable`` environment.
* :mod:`.aggregate`: from per-episode rows to per-seed scores, normalisation (to BC per task, or to
  random/human reference scores), and the aggregate table printed by ``gabril-bench report --stats``.
* :mod:`.reference`: random and human reference scores for the paper's 15 games, with their source.
* :mod:`.scaling`: which tasks belong to the Fig. 5 scaling studies and at which x value.
"""
