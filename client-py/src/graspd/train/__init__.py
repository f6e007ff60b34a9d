"""Training data for a learned grasp-quality model.

- :mod:`graspd.train.grasp_data` — labels from physics: PlanGrasps candidates on simulated D435
  frames of *training* scenes, each executed with the grasp-success procedure of PROTOCOLS §2
  (``python -m graspd.train grasp-data``, ``make grasp-data``). The training/evaluation split is
  a checked rule (:func:`graspd.train.grasp_data.check_training_spec`).

Needs ``pybullet`` (the ``sim`` extra) and a running or startable graspd server.
"""
