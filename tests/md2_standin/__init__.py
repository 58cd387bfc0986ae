"""A small stand-in for nianticlabs/monodepth2 (b676244), written for the adapter tests.

CI has no Monodepth2 checkout, so this package mimics its *documented structure* only: the
``Trainer`` attribute and method names, the input/output dict keys, the decoder's
``convs[("dispconv", s)]`` layout, ``disp_to_depth`` and the calls that break on current libraries
(``PIL.Image.ANTIALIAS``, ``ColorJitter.get_params(...)`` used as a transform, ``val_iter.next()``).
The implementation is our own and deliberately tiny (a few thousand parameters); it is not
Monodepth2's code.
"""
