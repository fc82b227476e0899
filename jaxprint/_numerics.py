"""Numerical helpers shared by the analytic solvers.

Every helper here is safe at its singular point: finite value *and* finite gradient (STYLE.md item 6). The
pattern is the "double where": the unsafe branch is evaluated on a harmless stand-in input, so its gradient
never produces ``0 * inf``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "gauss_legendre",
    "safe_log",
    "safe_pow",
    "one_minus_pow_over_p",
    "is_concrete",
    "check_value",
    "float_dtype",
    "warn_if_float32",
]


@functools.lru_cache(maxsize=64)
def _gauss_legendre_np(order: int) -> tuple[np.ndarray, np.ndarray]:
    nodes, weights = np.polynomial.legendre.leggauss(order)
    return nodes, weights


def gauss_legendre(order: int, dtype=None) -> tuple[jax.Array, jax.Array]:
    """Gauss–Legendre nodes and weights on [-1, 1] (static ``order``; exact for polynomials of degree 2·order-1)."""
    if not isinstance(order, int) or order < 1:
        raise ValueError(f"quadrature order must be a positive integer, got {order!r}")
    nodes, weights = _gauss_legendre_np(order)
    dtype = float_dtype() if dtype is None else dtype
    return jnp.asarray(nodes, dtype=dtype), jnp.asarray(weights, dtype=dtype)


def float_dtype():
    """The default floating dtype of this JAX session (float64 when ``jax_enable_x64`` is on)."""
    return jnp.dtype(jnp.result_type(float))


def as_float(value) -> jax.Array:
    """``value`` as a floating array, following the input (jaxprint's dtype policy): a floating array keeps
    its dtype (float32 stays float32 under x64); Python numbers, integers and booleans get JAX's default
    float (float64 with ``jax_enable_x64``, else float32)."""
    dtype = getattr(value, "dtype", None)
    if dtype is not None and jnp.issubdtype(dtype, jnp.floating):
        return jnp.asarray(value)
    return jnp.asarray(value, dtype=float_dtype())


def warn_if_float32(where: str) -> None:
    """Warn (once per call site) that an accuracy-critical solver runs in single precision."""
    if float_dtype() != jnp.float64:
        import warnings

        warnings.warn(
            f"{where} is an accuracy-critical float64 solver but JAX runs in float32; enable it with "
            "jax.config.update('jax_enable_x64', True) (the jaxprint CLI does this for you).",
            stacklevel=3,
        )


def safe_log(x: jax.Array) -> jax.Array:
    """``log(x)`` for x > 0 and ``-inf`` for x == 0, with a zero (not NaN) gradient at x == 0."""
    positive = x > 0
    return jnp.where(positive, jnp.log(jnp.where(positive, x, 1.0)), -jnp.inf)


def safe_pow(x: jax.Array, p: jax.Array) -> jax.Array:
    """``x**p`` for x >= 0, p >= 0, equal to 0 (1 if p == 0) at x == 0 with finite gradients in x and p there."""
    positive = x > 0
    xs = jnp.where(positive, x, 1.0)
    at_zero = jnp.where(p == 0, 1.0, 0.0)  # 0**0 = 1 (a Cross model with alpha = 0 at zero shear)
    return jnp.where(positive, jnp.exp(p * jnp.log(xs)), at_zero)


def one_minus_pow_over_p(ratio: jax.Array, p: jax.Array) -> jax.Array:
    """``(1 - ratio**p) / p`` for 0 <= ratio <= 1, continuous through p = 0 where it tends to ``-log(ratio)``.

    Used for integrals of r**(p-1) over [lo, hi] = hi**p (1 - (lo/hi)**p) / p (pub1 eqs S-69/S-70 in one
    branch-free form). ``ratio == 0`` gives 1/p for p > 0.
    """
    positive = ratio > 0
    log_ratio = jnp.log(jnp.where(positive, ratio, 1.0))
    small = jnp.abs(p) < 1e-8
    p_safe = jnp.where(small, 1.0, p)
    general = -jnp.expm1(p_safe * log_ratio) / p_safe
    # second-order series in p*log(ratio) around p = 0
    series = -log_ratio * (1.0 + 0.5 * p * log_ratio)
    value = jnp.where(small, series, general)
    return jnp.where(positive, value, 1.0 / jnp.where(p > 0, p, 1.0))


def is_concrete(*values) -> bool:
    """True if no argument is (or contains) a JAX tracer, i.e. values can be checked in Python."""
    for value in jax.tree_util.tree_leaves(values):
        if isinstance(value, jax.core.Tracer):
            return False
    return True


def check_value(
    owner: str,
    name: str,
    value,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> None:
    """Raise ``ValueError`` naming ``owner.name``, the offending value and the valid range.

    Skipped silently for traced values (they are checked, where needed, by a status field inside jit).
    """
    if not is_concrete(value):
        return
    arr = np.asarray(value, dtype=float)
    lo_br = "(" if (low_open or low is None) else "["
    hi_br = ")" if (high_open or high is None) else "]"
    lo_txt = "-inf" if low is None else f"{low:g}"
    hi_txt = "inf" if high is None else f"{high:g}"
    valid = f"{lo_br}{lo_txt}, {hi_txt}{hi_br}{(' ' + unit) if unit else ''}"
    bad = ~np.isfinite(arr)
    if low is not None:
        bad |= (arr <= low) if low_open else (arr < low)
    if high is not None:
        bad |= (arr >= high) if high_open else (arr > high)
    if np.any(bad):
        shown = float(arr[bad].ravel()[0]) if arr.ndim else float(arr)
        raise ValueError(f"{owner}: parameter '{name}' = {shown!r} is outside the valid range {valid}")
