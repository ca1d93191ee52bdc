"""zennet designer: the mathematics of distributed delayed control (no network, no I/O).

Modules, one job each:

- :mod:`designer.graphs`          graphs, Laplacians and their spectra
- :mod:`designer.lqr`             node-level LQR (3.14)-(3.15), regular form (3.13), T-hat (3.16)
- :mod:`designer.distributed_gain` Theorem 3.3.1 (3.30)-(3.33) and its vertex variant (3.54)
- :mod:`designer.costs`           Trace(Ps) (3.132), Trace(P*) (3.130), Borrelli-Keviczky (3.114)/(3.133)
- :mod:`designer.lmi`             tri-state LMI feasibility on the homogeneous problem
- :mod:`designer.delay_lmis`      Propositions 4, 5 and 6 of appendix B
- :mod:`designer.bisection`       Table 3.1 bisection with a tri-state verdict
- :mod:`designer.delay_margin`    exact delay margin and spectral abscissa of x' = A0 x + A1 x(t - tau)
- :mod:`designer.modal`           modal (Laplacian) and block (axis) reduction of the network system
- :mod:`designer.design`          the chapter 3 pipeline behind ``zennet design``
"""
