"""tgmp_train.storage."""
