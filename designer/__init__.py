"""zennet designer: the mathematics of distributed delayed control (no network, no I/O).

One call per job, on array-likes (or a plant object with ``.A``, ``.B``, ``.C``), with frozen
results back:

- :func:`distributed_lqr`          chapter 3: K and Phi of u_i = -K x_i - Phi K z_i(t - tau) (3.58)
- :func:`delay_lqr`                chapter 4: K of u_i = -K x_i - H z_i(t - tau) (4.5), three theorems
- :func:`delayed_output_feedback`  chapter 5: (k1, k2, tau) of the delayed output feedback (5.9)
- :func:`delay_margin`             exact delay margin of x' = A0 x + A1 x(t - tau), its intervals
- :func:`delay_bound`              a certified delay bound of that system (Props 4, 5, 6 of appendix B)
- :func:`network_delay_bounds`     every bound and the exact margin of a design's closed loop
- :func:`simulate`                 the reference simulator on a design's ``law``

Modules, one job each: :mod:`graphs` (Laplacians), :mod:`lqr` (3.13)-(3.16),
:mod:`distributed_gain` (Theorem 3.3.1), :mod:`costs`, :mod:`chapter4`, :mod:`chapter5`,
:mod:`lmi` (tri-state LMI feasibility), :mod:`delay_lmis` (appendix B), :mod:`bisection`,
:mod:`characteristic` (roots, crossings, margins), :mod:`modal`, :mod:`laws`, :mod:`simulator`,
:mod:`metrics`, :mod:`discretize`, :mod:`models`.
"""

from designer import graphs, models
from designer.bisection import DelayBound
from designer.characteristic import DelayMargin, delay_margin, spectral_abscissa
from designer.delay_bounds import NetworkDelayBounds, delay_bound, network_delay_bounds
from designer.delay_lqr import DelayLqrDesign, delay_lqr
from designer.distributed_lqr import DistributedLqrDesign, distributed_lqr
from designer.errors import ZennetError
from designer.laws import LinearDelayLaw
from designer.output_feedback import OutputFeedbackDesign, delayed_output_feedback
from designer.simulator import DelayInput, Trajectory, simulate

__all__ = [
    "distributed_lqr", "delay_lqr", "delayed_output_feedback", "delay_margin", "delay_bound",
    "network_delay_bounds", "simulate", "spectral_abscissa",
    "DistributedLqrDesign", "DelayLqrDesign", "OutputFeedbackDesign", "DelayMargin", "DelayBound",
    "NetworkDelayBounds", "LinearDelayLaw", "DelayInput", "Trajectory", "ZennetError", "graphs", "models",
]
