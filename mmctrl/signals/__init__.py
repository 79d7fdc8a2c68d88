"""The signals of a run: the reference trajectory the controllers track (``reference``) and
the log a run records (``log``). It sits below the controllers and the plants, which
read the one and write the other; it may import the top-level leaves, ``kernels`` and
``model``.
"""
