"""The PAAD model and its training: the network (``network``, ``resnet``), the loss, the
shard loader (``chunks`` plans the chunk reads, ``stream`` turns them into batches,
``mirror`` mirrors the flipped rows, ``loader`` delivers them from threads or processes),
augmentation, training and evaluation with the paper's metrics, checkpoints, and torchrun
(``ranks``, ``distributed``). The only stage that imports torch at module level."""
