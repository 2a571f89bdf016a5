"""Batch fixed-step RK4 and adaptive Dormand–Prince 5(4) with event location, and a
``solve_ivp`` reference path.

The physics-independent numerical core (docs/architecture.md#state-and-batches, #seeding;
docs/models.md#integration). A *batch* is a state array of shape ``(n_state, n)``: one column
("lane") per Monte Carlo case, all advanced together by the classical fourth-order Runge-Kutta
method (Hairer, Nørsett & Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., §II.1),
element by element per lane, so a lane's result does not depend on its batch (bit for bit).
Event crossings are located by a vectorised Illinois iteration (Dahlquist & Björck, *Numerical
Methods*, §6.2) on the size of a partial RK4 step. Small units, one job each, after scipy's
``integrate/_ivp``:

* :mod:`.core`: array aliases, the one ``on_step`` signature (:class:`MaskedStepCallback`),
  status codes, :class:`Samples`, :class:`BatchResult`;
* :mod:`.events`: :class:`Event` and the crossing test;
* :mod:`.stepper`: the RK4 step (first stage same as last), the active lanes and their
  retirement;
* :mod:`.dopri`: the Dormand–Prince 5(4) step, its error estimate and per-lane step control
  (Dormand & Prince 1980; Hairer, Nørsett & Wanner, §II.4–5);
* :mod:`.crossings`: crossing detection in the step loop;
* :mod:`.locator`: the Illinois locator, run on all crossings after the step loop;
* :mod:`.recorder`: trajectory samples of the kept lanes;
* :mod:`.batch`: :func:`rk4_batch` / :func:`integrate_batch`, the loop composing them, with its
  inputs in :class:`BatchProblem` and options in :class:`StepOptions`;
* :mod:`.reference`: the :func:`scipy.integrate.solve_ivp` (DOP853) reference path.
"""

from .batch import BatchProblem, StepOptions, integrate_batch, rk4_batch
from .core import (
    RHS,
    STATUS_MAX_STEPS,
    STATUS_NONFINITE,
    STATUS_T_END,
    Array,
    BatchResult,
    BoolArray,
    EventFn,
    IntArray,
    MaskedStepCallback,
    Maxima,
    Samples,
    StepCallback,
)
from .dopri import AdaptiveControl
from .events import Event
from .reference import SolverOptions, solve_ivp_reference, solve_ivp_reference_batch

__all__ = [
    "RHS", "STATUS_MAX_STEPS", "STATUS_NONFINITE", "STATUS_T_END", "AdaptiveControl", "Array",
    "BatchProblem", "BatchResult", "BoolArray", "Event", "EventFn", "IntArray",
    "MaskedStepCallback", "Maxima",
    "Samples",
    "SolverOptions", "StepCallback", "StepOptions", "integrate_batch", "rk4_batch",
    "solve_ivp_reference", "solve_ivp_reference_batch",
]
