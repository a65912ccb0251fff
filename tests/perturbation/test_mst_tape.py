"""The compiled tape of a generated case's evaluate gives the module's own values (docs/engine.md)."""

import numpy as np
import pytest

from pendabsorb.model.parameters import Parameters
from pendabsorb.perturbation import tape
from pendabsorb.perturbation.cases import get_case
from pendabsorb.perturbation.solution import SMALL_DIVISOR_TOL


def _close(got, ref):
    for g, r in zip(got, ref):
        assert g.shape == r.shape and g.dtype == r.dtype
        if r.dtype == bool:
            np.testing.assert_array_equal(g, r)
        else:  # rounding only: the tape does the module's arithmetic statement by statement
            np.testing.assert_allclose(g, r, rtol=1e-11, atol=1e-13 * max(1.0, float(np.max(np.abs(r)))))


@pytest.mark.parametrize("model, resonance, order, preset", [
    ("centered", "primary", 3, "primary"),
    ("exact", "pivot-absorber,internal-2to1", 3, "saturation"),
    ("printed", "primary,internal-1to1", 3, "internal-1to1"),
    ("centered", "primary", 5, "primary"),
])
def test_tape_equals_the_generated_evaluate(model, resonance, order, preset):
    case = get_case(model, resonance, None, order)
    tp = tape.tape_of(case.module)
    assert tp is not None
    p = Parameters.preset(preset, model)
    inp = case.inputs(p)
    _close(tape.run(tp, inp, SMALL_DIVISOR_TOL), case.module.evaluate(inp, SMALL_DIVISOR_TOL))
    # columns: one input varying (only what depends on it is re-run), then several at once
    cols = np.repeat(inp[:, None], 7, axis=1)
    cols[14] *= np.linspace(0.9, 1.1, 7)
    _close(tape.run(tp, cols, SMALL_DIVISOR_TOL), case.module.evaluate(cols, SMALL_DIVISOR_TOL))
    cols[13] *= np.linspace(1.2, 0.8, 7)
    cols[15] *= np.linspace(0.5, 1.0, 7)
    cols[9] += np.linspace(0.0, 3.0, 7)
    _close(tape.run(tp, cols, SMALL_DIVISOR_TOL), case.module.evaluate(cols, SMALL_DIVISOR_TOL))


def test_small_divisor_is_flagged_and_dropped_as_the_module_does():
    # the 1:1 tuned preset under the primary set alone: omega2 = omega1 is a small divisor
    case = get_case("centered", "primary", None, 3)
    inp = case.inputs(Parameters.preset("internal-1to1", "centered"))
    got, ref = tape.run(tape.tape_of(case.module), inp, SMALL_DIVISOR_TOL), case.module.evaluate(inp, SMALL_DIVISOR_TOL)
    assert ref[3].any()
    _close(got, ref)
    assert np.all(np.isfinite(got[1]))  # dropped, never divided by


def test_a_statement_it_cannot_translate_falls_back_to_the_module():
    import types

    mod = types.ModuleType("not_generated")
    mod.SOURCE = "def evaluate(inp, tol):\n    M, m = inp[0], inp[1]\n    x = foo(M)\n    return x\n"
    assert tape.tape_of(mod) is None


def test_a_damaged_cached_tape_is_translated_again(tmp_path, monkeypatch):
    import types

    monkeypatch.setenv("PENDABSORB_CACHE", str(tmp_path))
    case = get_case("centered", "primary", None, 3)
    src = tape._source(case.module)
    mod = types.ModuleType("centered__primary_copy")
    exec(compile(src, "<copy>", "exec"), mod.__dict__)
    mod.SOURCE = src
    first = tape.tape_of(mod)
    (cached,) = tmp_path.glob("tape__centered__primary_copy__*.npz")
    cached.write_bytes(b"not a zip file")
    tape.tape_of.cache_clear()
    again = tape.tape_of(mod)
    np.testing.assert_array_equal(again["ops"], first["ops"])
