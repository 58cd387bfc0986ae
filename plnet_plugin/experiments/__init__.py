"""The experiment harness: the paper's Table 3 ablation and the demo on the synthetic benchmark.

Not part of the library API; ``plnet ablate`` and ``plnet demo`` are thin command lines over it.

- :mod:`~plnet_plugin.experiments.budget`: the training budgets (:class:`AblationBudget`,
  :class:`DemoBudget`); :mod:`~plnet_plugin.experiments.budget_cli`: their flags;
- :mod:`~plnet_plugin.experiments.rows`: the Table 3 rows and the table of their results;
- :mod:`~plnet_plugin.experiments.runs`: data, one training run (kept when already finished)
  and its evaluation, and the constant-depth reference;
- :mod:`~plnet_plugin.experiments.comparison_figures`: point-cloud and example figures;
- :mod:`~plnet_plugin.experiments.ablation` and :mod:`~plnet_plugin.experiments.demo`: the two
  experiments.
"""
