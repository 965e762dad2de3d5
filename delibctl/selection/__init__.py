"""The selection core: from an instance's features to the arm (process, algorithm) to run.

The coordinator's rule is one learner among several here: each learner takes the features of
past instances and the loss every arm had on them (lower is better, NaN where an arm was not
scored) and returns a model that chooses an arm for new instances. Learners are registered in
:data:`delibctl.registry.LEARNERS`; ``aslib evaluate --selector NAME`` and the robot's
``learnt`` coordinator build them by name. Pure: arrays in, arrays out.

- :mod:`.learner`: the ``Learner`` / ``Model`` interface, feature imputation, loss scaling, folds
  and held-out choices;
- :mod:`.classes`: the paper's class table over binned features (``bins``) and the single best (``sbs``);
- :mod:`.forests`: per-arm regression and pairwise cost-sensitive classification (scikit-learn);
- :mod:`.partition`: a learned partition, a tree whose leaves are problem classes holding the
  paper's profile table;
- :mod:`.pairregr`: pairwise regression of every pair of arms' loss difference;
- :mod:`.crossval`: folds, and ``auto``, which picks a learner by cross-validation inside the
  training data only; :mod:`.ensemble` lets the best of that cross-validation vote and
  :mod:`.stack` averages (or stacks) the predicted losses of its regressors;
- :mod:`.presolve`: a pre-solver run for a short budget ahead of a selector (the OASC practice),
  searched on the training rows' held-out choices (``Learner.fit_scheduled``).
"""
