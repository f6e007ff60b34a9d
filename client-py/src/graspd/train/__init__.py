"""A learned grasp-quality model, from labels to the exported TorchScript module.

- :mod:`graspd.train.grasp_data` — labels from physics: PlanGrasps candidates on simulated D435
  frames of *training* scenes, each executed with the grasp-success procedure of PROTOCOLS §2
  (``python -m graspd.train grasp-data``, ``make grasp-data``). The training/evaluation split is
  a checked rule (:func:`graspd.train.grasp_data.check_training_spec`).
- :mod:`graspd.train.features` — the server's grasp-quality features of every labelled
  candidate (PlanGrasps ``return_features`` on the stored frame, matched by rank and pose;
  ``python -m graspd.train features``).
- :mod:`graspd.train.grasp_model` — training split by object, validation metrics, and the export
  the server loads (``python -m graspd.train grasp-model``; ``make train-grasp-model`` runs the
  three).
- :mod:`graspd.train.cli` — the command line.

Needs ``pybullet`` (the ``sim`` extra), ``torch`` and ``tqdm`` for the model (the ``rl`` extra),
and a running or startable graspd server.
"""
