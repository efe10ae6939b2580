"""The kernels' compiler: loops vectorised VECTOR_LANES lanes wide (on AVX2; the normals'
NORMALS_LANES), sums kept in order, and only the kernels' own compilations affected."""

import os
import re
from collections import Counter

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from bluerov_cli import _kernels, _normals_kernels  # noqa: E402
from bluerov_cli._kernels import VECTOR_LANES, KernelCompiler, NoAliasCompiler  # noqa: E402

widened = pytest.mark.skipif(VECTOR_LANES == 0, reason="LLVM chooses the lanes on this processor")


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


def _lanes_multiplying_by(ir: str, factor: str) -> int:
    """The widest vector of the products by the constant ``factor`` (LLVM's spelling, e.g.
    ``5.000000e-01``) in LLVM IR (0 if none: the loop was left scalar)."""
    constant = re.escape(f"double {factor}")
    return max((int(lanes) for lanes in re.findall(
        rf"fmul <(\d+) x double> %[\w.]+, (?:splat \({constant}\)|<{constant})", ir)),
        default=0)


def _copy(function):
    """A new function object of ``function``'s code: numba compiles each one afresh."""
    return type(function)(function.__code__, function.__globals__, function.__name__,
                          function.__defaults__, function.__closure__)


@widened
def test_kernels_loops_take_vector_lanes_at_a_time_and_the_others_the_compilers_own():
    before = _vectors(_compiled(_copy(_loop))[1])
    if f"<{VECTOR_LANES} x double>" in before:
        pytest.skip("LLVM's own choice is already VECTOR_LANES lanes on this processor")
    for compiler, lanes in ((KernelCompiler, VECTOR_LANES), (NoAliasCompiler, VECTOR_LANES),
                            (_normals_kernels.NormalsCompiler, _normals_kernels.NORMALS_LANES)):
        kernel, ir = _compiled(_copy(_loop), pipeline_class=compiler)
        assert _lanes_multiplying_by(ir, "3.000000e+00") == lanes
        x = np.arange(37.0)
        out = np.empty_like(x)
        kernel(x, out)
        np.testing.assert_array_equal(out, x * 3.0 + 1.0)  # lanes and remainder, same bits
    assert _kernels._LANES_DEPTH == [0]
    # a function compiled after the kernels gets LLVM's own choice again
    assert _vectors(_compiled(_copy(_loop))[1]) == before


@widened
def test_a_kernel_compiling_its_callee_keeps_its_lanes_and_a_failed_compilation_gives_them_back():
    inner = numba.njit(pipeline_class=KernelCompiler)(_copy(_loop))  # compiled inside the outer
    _, ir = _compiled(_loop_calling(inner), pipeline_class=KernelCompiler)
    assert _lanes_multiplying_by(ir, "3.000000e+00") == VECTOR_LANES  # the callee's loop
    assert _lanes_multiplying_by(ir, "5.000000e-01") == VECTOR_LANES  # the caller's own
    before = _vectors(_compiled(_copy(_loop))[1])

    def wrong(x, out):
        out[0] = x.no_such_attribute

    with pytest.raises(numba.core.errors.TypingError):
        _compiled(wrong, pipeline_class=KernelCompiler)
    assert _kernels._LANES_DEPTH == [0]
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


def _sum(x, out):
    total = 0.0
    for k in range(x.shape[0]):
        total += x[k]
    out[0] = total


def test_a_sum_in_a_kernel_keeps_its_order_and_its_bits():
    # a forced width would let LLVM add in eight partial sums, another rounding
    kernel, ir = _compiled(_sum, pipeline_class=KernelCompiler)
    x = np.random.default_rng(1).normal(size=1001) * np.logspace(-8.0, 8.0, 1001)
    out = np.zeros(1)
    kernel(x, out)
    total = 0.0
    for value in x.tolist():
        total += value
    assert out[0] == total
    assert "vector.reduce" not in ir


def test_every_cached_kernel_is_compiled_with_the_kernels_compiler():
    dispatchers = [(module.__name__, name, value)
                   for module in (_kernels, _normals_kernels)
                   for name, item in vars(module).items()
                   for value in (item.values() if isinstance(item, dict) else [item])
                   if isinstance(value, numba.core.dispatcher.Dispatcher)]
    cached = [(module, name) for module, name, d in dispatchers
              if not isinstance(d._cache, numba.core.caching.NullCache)]
    assert len(cached) >= 30  # the kinds' fields, steps, runs, booked runs; the normals
    assert [(module, name) for module, name, d in dispatchers
            if not isinstance(d._cache, (numba.core.caching.NullCache, _kernels._KernelCache))
            ] == []
    assert [(module, name) for module, name, d in dispatchers
            if not issubclass(d._compiler.pipeline_class, KernelCompiler)] == []


_LOAD_AND_RUN = """
import sys
import numpy as np
from bluerov_cli.config import load_case
from bluerov_cli.simulate import simulate
result = simulate(load_case(sys.argv[1]).scenarios()[:2])
registries = [m for m in ("numba.np.arraymath", "numba.np.linalg", "scipy.linalg")
              if m in sys.modules]
np.save(sys.argv[2], result.signal("x"))

import numba  # a function compiled afterwards finds numba's registries loaded by its compiler
dot = numba.njit(lambda a: np.dot(a, a) + np.sinc(a[0]))
assert dot(np.arange(3.0)) == 5.0 + np.sinc(0.0)
print(registries)
"""


def test_cached_kernels_load_and_run_without_numba_registries(tmp_path):
    """A process that only loads cached kernels runs them without numba's registries (nor
    scipy.linalg), with the bits of a process that has them, and still compiles afterwards."""
    import subprocess
    import sys

    from conftest import BASE_CASE

    from bluerov_cli.config import load_case
    from bluerov_cli.engines import ENGINE
    from bluerov_cli.simulate import simulate

    if ENGINE != "numba":
        pytest.skip("the NumPy engine is chosen (BLUEROV_ENGINE)")
    here = simulate(load_case(BASE_CASE).scenarios()[:2]).signal("x")  # fills the cache too
    done = subprocess.run([sys.executable, "-c", _LOAD_AND_RUN, str(BASE_CASE),
                           str(tmp_path / "x.npy")], capture_output=True, text=True, check=True,
                          env=os.environ)
    assert done.stdout.strip() == "[]"
    assert np.load(tmp_path / "x.npy").view(np.uint64).tolist() == here.view(np.uint64).tolist()
