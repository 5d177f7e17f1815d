"""Policy training: a recipe file -> one run of ``lerobot-train`` or of our loop on LeRobot's blocks.

* :mod:`pianoverse.train.recipe`: read a recipe, flatten it into ``lerobot-train`` flags, run it
  (``pianoverse train``);
* :mod:`pianoverse.train.sources`: where the training frames come from (``data_source`` in a recipe);
* :mod:`pianoverse.train.loop`: the loop for a source that is not LeRobot's own dataset
  (``python -m pianoverse.train.loop``);
* :mod:`pianoverse.train.progress`: the loop's progress channel (``train_progress.json``, a callback);
* :mod:`pianoverse.train.dagger`: DAgger rounds on a trained policy, the IK specialist labelling.

Nothing heavy is imported here: torch and lerobot load inside the functions that need them.
"""
