"""The compile layer: the cache of exported programs and the sharding of batches."""
