"""Evaluation of graspd against the protocols of PROTOCOLS.md.

- :mod:`graspd.eval.stats` — Wilson intervals and paired differences;
- :mod:`graspd.eval.grasps` — the grasp-success protocol (§2): rankings against random on the
  same simulated scenes; our headline (``drop`` scenes) and the field's clutter removal
  (``pile``/``packed`` scenes, the field's round rule, GSR and DR);
- :mod:`graspd.eval.cli` — the ``graspd-eval`` command.
"""

from graspd.eval.stats import newcombe_paired, paired_bootstrap, wilson

__all__ = ["newcombe_paired", "paired_bootstrap", "wilson"]
