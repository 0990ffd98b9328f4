"""tgmp_train.algorithms."""
