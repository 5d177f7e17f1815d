"""Orchestrators over the library's commands: each stage calls the same function as its own command.

* :mod:`pianoverse.pipelines.compare`: the scaling study behind ``pianoverse compare RECIPE.yaml`` (models x
  training-set sizes, trained then evaluated in- and out-of-distribution, one table);
* :mod:`pianoverse.pipelines.demo`: the whole pipeline at CPU scale behind ``pianoverse demo``.
"""
