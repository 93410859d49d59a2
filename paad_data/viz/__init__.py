"""Pictures of datasets, recordings and runs: datapoint previews (``preview``, and
``frame`` for what extraction makes at one moment of a recording), the dataset card
(``card``, ``timeline``) and the figures of training and evaluation."""
