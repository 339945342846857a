def outdoor(seed, clutter=1.0):
    raise NotImplementedError
