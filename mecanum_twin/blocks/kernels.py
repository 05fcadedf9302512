"""What the built-in blocks' kernels share: their calling convention and the array layout.

Each built-in controller and observer has a kernel: a compiled function over a batch of B runs that writes
its outputs into arrays the caller provides and updates the block's state arrays in place. The block's Python
method (``compute``, ``update``) calls it, so the Python loop and a compiled loop run the same code.

Calling convention (one per block kind; every array C-contiguous float64, (B, 3) unless said):

* controller ``kernel(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out)``: ``y`` the
  measured pose, ``q_v_hat`` the observer's velocity, the reference's row; ``tau_out`` (B, 3) receives
  ``tau``, ``internals_out`` (n, B, 3) the block's ``INTERNALS`` in their order (n = 0 for PID).
* observer ``kernel(args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out)``: the pose measured now,
  the force applied over the last ``dt``, the plant's true velocity (only the exact observer reads it); the
  estimate for now into the two outputs. ``dt <= 0`` keeps the estimate and only takes the measurement.
* ``args = block.kernel_args(dt)``: the block's parameter and state arrays (the objects the block mutates)
  and the coefficients for the period ``dt``, as the kernel's own :class:`~typing.NamedTuple` (``PidArgs``,
  ``HgoArgs``, ...; the kernel reads its fields by name); read it after ``reset()`` (reset and a state
  assigned from outside rebind the arrays).
* ``block.kernel``: the kernel, or None for a block without one (a user's own numpy block);
  :func:`kernel_of` says whether a block's own method is its kernel's (a subclass that overrides
  ``compute``/``update`` runs on the Python path).
* A kernel module registers each kernel for its arguments' class (:func:`controller_kernel`,
  :func:`observer_kernel`); compiled code calls :func:`controller_step`/:func:`observer_step`, which numba
  resolves, when it compiles the caller, to the kernel registered for the arguments' type, compiled in place
  (its Python function inlined, with the kernels' options). So one compiled loop serves every block without
  taking a kernel as an argument (numba caches no function that does), specialized for each (controller,
  observer) it meets, and a block the tables do not know (:func:`registered`) runs on the Python loop.

The voltage map (23) and the supply limit: :mod:`mecanum_twin.model.vmap`.

Bit-identity with the numpy formulas: each equation's function is one numpy-generic expression
(:func:`~mecanum_twin.compiled.jitable`) evaluated per element in the order numpy evaluates it on arrays;
``x ** 2`` is ``x * x`` in both (numpy's square, numba's integer power), ``np.sign`` and ``np.cbrt`` are numpy's
rules and the C library's cbrt, and ``**`` with a float exponent is the C library's pow in both.

numba's on-disk cache of a kernel is invalidated when the kernel's own file changes, not when a function it
calls from another file does (numba's documented limit): after editing such a function (``params.drift``,
``params.coriolis_xy``) delete the cache (the ``*.nbi``/``*.nbc`` files under ``kernels/__pycache__``, or
under ``NUMBA_CACHE_DIR`` where that is set).
"""
from __future__ import annotations

from mecanum_twin.compiled import jit  # (first: it turns SVML off before numba is imported)
from numba.extending import overload  # noqa: E402

CONTROLLERS: dict = {}   # a controller kernel's arguments class -> the kernel (controller_kernel)
OBSERVERS: dict = {}     # an observer kernel's arguments class -> the kernel (observer_kernel)


def _register(table: dict, args_type):
    def register(kernel):
        if args_type in table:
            raise ValueError(f"{args_type.__name__} has a kernel already: {table[args_type]}")
        table[args_type] = kernel
        return kernel
    return register


def controller_kernel(args_type):
    """Decorator: ``kernel`` is the controller kernel for arguments of class ``args_type``."""
    return _register(CONTROLLERS, args_type)


def observer_kernel(args_type):
    """Decorator: ``kernel`` is the observer kernel for arguments of class ``args_type``."""
    return _register(OBSERVERS, args_type)


def registered(table: dict, kernel) -> bool:
    """Whether ``kernel`` is one of ``table``'s (:data:`CONTROLLERS`, :data:`OBSERVERS`): the one
    :func:`controller_step`/:func:`observer_step` call for its arguments' class."""
    return kernel is not None and any(k is kernel for k in table.values())


def controller_step(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out):
    """The controller kernel registered for ``args``' class (the convention above)."""
    CONTROLLERS[type(args)](args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out)


def observer_step(args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out):
    """The observer kernel registered for ``args``' class (the convention above)."""
    OBSERVERS[type(args)](args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out)


def _kernel_for(table: dict, args):
    """The Python function of the kernel registered for a numba type of arguments (a named tuple's class), or
    None: numba compiles it in place of the call, with the kernel's options (a call of the kernel's own
    dispatcher from the overload would pass every array of the arguments once more per call)."""
    kernel = table.get(getattr(args, "instance_class", None))
    return None if kernel is None else kernel.py_func


# the options the kernels are compiled with (mecanum_twin.compiled.jit's), for the overloads that compile them
_KERNEL_OPTIONS = {k: v for k, v in jit(lambda: None).targetoptions.items() if k in ("fastmath", "error_model")}


@overload(controller_step, jit_options=_KERNEL_OPTIONS, inline="always")
def _controller_step(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out):
    return _kernel_for(CONTROLLERS, args)


@overload(observer_step, jit_options=_KERNEL_OPTIONS, inline="always")
def _observer_step(args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out):
    return _kernel_for(OBSERVERS, args)


def kernel_of(block, method: str):
    """``block.kernel`` when ``method`` (``"compute"``, ``"update"``) is the one of the class that gave the
    kernel, else None: a subclass overriding the method but not the kernel runs its own Python."""
    kernel = getattr(block, "kernel", None)
    if kernel is None:
        return None
    mro = type(block).__mro__
    owner = next((c for c in mro if "kernel" in c.__dict__), None)
    defines = next((c for c in mro if method in c.__dict__), None)
    if owner is None or defines is None:    # attributes forwarded from another object (a wrapper): not ours
        return None
    return kernel if issubclass(owner, defines) else None


PLANT_METHODS = ("step", "measure", "info")     # the plant's methods a compiled loop stands in for


def plant_kernel(plant):
    """``plant.kernel`` (its step's kernel) when the plant's ``step``, ``measure`` and ``info`` are those of the
    class that gave it, not a subclass's nor the instance's own (a wrapper: a test's): a compiled loop (the chunk
    loop, a replay's drive) may then stand in for them. Else None: the Python loop runs."""
    own = getattr(plant, "__dict__", {})
    if any(m in own for m in PLANT_METHODS):
        return None
    kernel = getattr(plant, "kernel", None)
    return kernel if kernel is not None and all(kernel_of(plant, m) is kernel for m in PLANT_METHODS) else None
