"""Parameters: validation, conversions between physical and scaled views, presets, JSON round trip."""

import dataclasses
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pendabsorb import ParameterError, Parameters
from pendabsorb.model.parameters import (
    PHYSICAL_NAMES,
    SCALED_NAMES,
    SCALED_TWIN,
    export_dict,
    load_parameters,
    static_sag,
)
from pendabsorb.model.presets import PRESETS

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
scaled_values = st.fixed_dictionaries({n: st.floats(min_value=0, max_value=5) for n in ("c1_hat", "c2_hat", "f_hat",
                                                                                          "a_hat", "b_hat")})


def test_reduced_parameters_follow_eq5_by_hand():
    p = Parameters(M=2.0, m=1.0, ell=1.0, ell0=0.5, g=9.81, k1=20.0, k2=0.0, C1=0.3, C2=0.4, F=0.6)
    r = p.reduced
    assert r.beta == pytest.approx(1 / 3)
    assert r.ellc == pytest.approx(3 / 3.5)
    assert r.W1 == pytest.approx(math.sqrt(9.81 * 3.5 / 3))
    assert r.c1 == pytest.approx(0.1) and r.c2 == pytest.approx(0.4) and r.f == pytest.approx(0.2)
    assert r.omega1_eq5 == pytest.approx(math.sqrt(9.81 * 3.5 / 3 / (1 + 2.25 / 3)))
    assert r.omega2 == pytest.approx(math.sqrt(20))
    assert r.u_s["printed"] == pytest.approx(9.81 / 20) and r.u_s["centered"] == 0
    # centered's linear frequencies are exactly Eq. (5)'s
    assert r.omega1_lin["centered"] == pytest.approx(r.omega1_eq5, rel=1e-15)
    assert r.omega2_lin["centered"] == r.omega2


@pytest.mark.parametrize("k2", [-0.5, 0.0, 2.0, 50.0])
def test_static_sag_solves_the_cubic(k2):
    us = static_sag(20.0, k2, 1.0, 9.81)
    assert 20 * us + k2 * us**3 == pytest.approx(9.81, rel=1e-13)
    assert 20 + 3 * k2 * us**2 > 0  # stable root


def test_sag_of_the_default_spring_is_not_small():
    # docs/physics.md section 2: about 0.47 m for k1 = 20 N/m, m = 1 kg (with a cubic term)
    assert 0.45 < Parameters(k1=20, m=1, k2=2.0).u_s("printed") < 0.49


@given(vals=scaled_values, eps=st.floats(min_value=0.01, max_value=0.5))
@settings(max_examples=60, deadline=None)
def test_scaled_round_trip(vals, eps):
    p = Parameters(eps=eps).with_values(**vals)
    s = p.scaled
    for k, v in vals.items():
        assert getattr(s, k) == pytest.approx(v, rel=1e-12, abs=1e-12)
    # and back: physical from scaled reproduces the physical values
    q = Parameters(eps=eps).with_values(**{k: getattr(s, k) for k in vals})
    for k in vals:
        twin = SCALED_TWIN[k][0]
        assert getattr(q, twin) == pytest.approx(getattr(p, twin), rel=1e-12, abs=1e-15)


def test_scaled_definitions():
    p = Parameters(eps=0.1).with_values(c1_hat=2.0, f_hat=3.0, gamma0=1.5, xi0=-2.0, a_hat=1.0)
    mt = p.m + p.M
    assert p.C1 / (p.ell**2 * mt) == pytest.approx(2.0 * 0.01)
    assert p.F / (p.ell**2 * mt) == pytest.approx(3.0 * 1e-3)
    assert p.phi0 == pytest.approx(0.15) and p.u0 == pytest.approx(-0.2) and p.a == pytest.approx(1e-3)


def test_physical_and_scaled_twin_together_is_an_error():
    with pytest.raises(ParameterError, match="f_hat"):
        Parameters().with_values(F=1.0, f_hat=2.0)


@pytest.mark.parametrize("name,value,fragment", [
    ("M", 0.0, "M > 0"), ("m", -1.0, "m > 0"), ("ell", 0.0, "ell > 0"), ("k1", -2.0, "k1 > 0"),
    ("g", 0.0, "g > 0"), ("eps", 0.0, "0 < eps <= 0.5"), ("eps", 0.6, "0 < eps <= 0.5"),
    ("C1", -0.1, "C1 >= 0"), ("a", -1.0, "a >= 0"), ("M", float("nan"), "finite"), ("k1", float("inf"), "finite"),
    ("phi0", 4.0, "pi"), ("k2", -1000.0, "static equilibrium"), ("F", 1e9, "<="),
])
def test_bad_values_name_the_parameter_and_range(name, value, fragment):
    with pytest.raises(ParameterError) as info:
        Parameters(**{name: value})
    assert isinstance(info.value, ValueError)
    assert info.value.name == name and fragment in str(info.value)


@given(name=st.sampled_from(PHYSICAL_NAMES),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5), st.none(),
                       st.booleans(), finite))
@settings(max_examples=300, deadline=None)
def test_any_single_value_is_either_accepted_or_named(name, value):
    try:
        p = Parameters(**{name: value})
    except ParameterError as exc:
        assert exc.name in (name, "k2", "u0")  # a value may make another one's range empty
        assert "allowed" in str(exc)
    else:
        assert math.isfinite(getattr(p, name))
        hash(p)  # usable as a cache key


@given(key=st.text(min_size=1, max_size=8).filter(lambda k: k not in PHYSICAL_NAMES + SCALED_NAMES))
@settings(max_examples=50, deadline=None)
def test_unknown_names_are_rejected(key):
    with pytest.raises(ParameterError, match="known parameter"):
        Parameters().with_values(**{key: 1.0})


def test_frozen_and_replace_revalidates():
    p = Parameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.M = 3.0
    with pytest.raises(ParameterError):
        dataclasses.replace(p, M=-1)
    assert dataclasses.replace(p, M=3.0).M == 3.0
    assert hash(Parameters()) == hash(Parameters())


@pytest.mark.parametrize("name", list(PRESETS))
@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_presets_are_tuned_to_the_model(name, model):
    p = Parameters.preset(name, model)
    w1, w2 = p.omega_linear(model)
    tune = PRESETS[name].tune
    if "internal-1to1" in tune:
        assert w2 == pytest.approx(w1, rel=1e-10)
    if "internal-2to1" in tune:
        assert w2 == pytest.approx(2 * w1, rel=1e-10)
    if tune in ("primary", "internal-1to1", "internal-2to1"):
        assert p.Omega1 == pytest.approx(w1, rel=1e-12)
    if tune == "pivot-pendulum":
        assert p.Omega == pytest.approx(w1) and p.b > 0
    for k, v in PRESETS[name].scaled.items():
        assert getattr(p.scaled, k) == pytest.approx(v)


def test_unknown_preset():
    with pytest.raises(ParameterError, match="preset"):
        Parameters.preset("nope")


def test_json_round_trip(tmp_path):
    p = Parameters.preset("internal-2to1", "exact")
    path = tmp_path / "p.json"
    path.write_text(p.to_json("exact"))
    q, model = load_parameters(str(path))
    assert q == p and model == "exact"
    assert json.loads(path.read_text())["scaled"]["f_hat"] == pytest.approx(1.0)
    assert load_parameters(export_dict(p))[0] == p


@pytest.mark.parametrize("text,fragment", [
    ("{not json", "valid JSON"), ("[1, 2]", "JSON object"), ('{"parameters": {"Q": 1}}', "physical parameter"),
    ('{"parameters": {"M": "heavy"}}', "a number"), ('{"parameters": {"M": -1}}', "M > 0"),
    ('{"parameters": {"M": 1}, "model": "wrong"}', "model"),
])
def test_bad_parameter_files(tmp_path, text, fragment):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ParameterError, match=fragment):
        load_parameters(str(path))
