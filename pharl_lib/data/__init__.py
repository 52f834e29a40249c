"""Paper §4.1: datasets. SimFall generator, real-dataset readers, unified benchmark, windows, clip cache."""
