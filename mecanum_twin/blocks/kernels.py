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
  and the coefficients for the period ``dt``, as a tuple; read it after ``reset()`` (reset and a state
  assigned from outside rebind the arrays).
* ``block.kernel``: the kernel, or None for a block without one (a user's own numpy block);
  :func:`kernel_of` says whether a block's own method is its kernel's (a subclass that overrides
  ``compute``/``update`` runs on the Python path).
* A compiled loop names the kernels it calls as module globals: numba never caches a jitted function that
  takes a kernel as an argument or closes over one (it compiles again in every process), while a module-level
  entry per kernel pair that passes them to a shared body taking them as arguments is cached.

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
