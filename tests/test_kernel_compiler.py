"""The kernels' compiler: loops vectorised VECTOR_LANES lanes wide, and only the kernels' own."""

import os
import re
from collections import Counter

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from bluerov_cli import _kernels  # noqa: E402
from bluerov_cli._kernels import VECTOR_LANES, KernelCompiler, NoAliasCompiler  # noqa: E402


def _loop(x, out):
    for k in range(x.shape[0]):
        out[k] = x[k] * 3.0 + 1.0


def _loop_calling(inner):
    def loop(x, out):
        inner(x, out)
        for k in range(x.shape[0]):
            out[k] = out[k] * 0.5
    return loop


def _compiled(function, **options):
    """``function`` compiled (not cached) for float64 vectors; the optimised LLVM IR."""
    kernel = numba.njit("void(float64[::1], float64[::1])", **options)(function)
    return kernel, kernel.inspect_llvm(kernel.signatures[0])


def _vectors(ir: str) -> Counter:
    """How many times each vector type of float64 occurs in LLVM IR (its names aside)."""
    return Counter(re.findall(r"<\d+ x double>", ir))


def _lanes_multiplying_by(ir: str, factor: str) -> set:
    """The vector widths of the products by the constant ``factor`` (LLVM's spelling, e.g.
    ``5.000000e-01``) in LLVM IR."""
    constant = re.escape(f"double {factor}")
    return {int(lanes) for lanes in re.findall(
        rf"fmul <(\d+) x double> %[\w.]+, (?:splat \({constant}\)|<{constant})", ir)}


def _copy(function):
    """A new function object of ``function``'s code: numba compiles each one afresh."""
    return type(function)(function.__code__, function.__globals__, function.__name__,
                          function.__defaults__, function.__closure__)


def test_kernels_loops_take_vector_lanes_at_a_time_and_the_others_the_compilers_own():
    before = _vectors(_compiled(_copy(_loop))[1])
    for compiler in (KernelCompiler, NoAliasCompiler):
        kernel, ir = _compiled(_copy(_loop), pipeline_class=compiler)
        assert _lanes_multiplying_by(ir, "3.000000e+00") == {VECTOR_LANES}
        x = np.arange(37.0)
        out = np.empty_like(x)
        kernel(x, out)
        np.testing.assert_array_equal(out, x * 3.0 + 1.0)  # lanes and remainder, same bits
    assert _kernels._WIDENED == [0]
    # a function compiled after the kernels gets LLVM's own choice again
    assert _vectors(_compiled(_copy(_loop))[1]) == before


def test_a_kernel_compiling_its_callee_keeps_its_lanes_and_a_failed_compilation_gives_them_back():
    inner = numba.njit(pipeline_class=KernelCompiler)(_copy(_loop))  # compiled inside the outer
    _, ir = _compiled(_loop_calling(inner), pipeline_class=KernelCompiler)
    assert _lanes_multiplying_by(ir, "3.000000e+00") == {VECTOR_LANES}  # the callee's loop
    assert _lanes_multiplying_by(ir, "5.000000e-01") == {VECTOR_LANES}  # the caller's own
    before = _vectors(_compiled(_copy(_loop))[1])

    def wrong(x, out):
        out[0] = x.no_such_attribute

    with pytest.raises(numba.core.errors.TypingError):
        _compiled(wrong, pipeline_class=KernelCompiler)
    assert _kernels._WIDENED == [0]
    assert _vectors(_compiled(_copy(_loop))[1]) == before


def _searching(x, out):
    for k in range(x.shape[0]):  # an early exit: a loop LLVM cannot vectorise
        if x[k] < 0.0:
            break
        out[k] = x[k]


def test_llvms_remarks_on_loops_it_could_not_vectorise_are_not_shown_and_the_rest_is(capfd):
    capfd.readouterr()
    kernel, _ = _compiled(_searching, pipeline_class=KernelCompiler)
    x, out = np.array([1.0, 2.0, -1.0, 3.0]), np.zeros(4)
    kernel(x, out)
    np.testing.assert_array_equal(out, [1.0, 2.0, 0.0, 0.0])
    assert "remark" not in capfd.readouterr().err
    with _kernels._without_vectoriser_remarks():
        os.write(2, b"before\nremark: <unknown>:0:0: loop not vectorized: a reason\n"
                    b"remark: <unknown>:0:0: loop not vectorized: another\nafter\n")
    assert capfd.readouterr().err == "before\nafter\n"
