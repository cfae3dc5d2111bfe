"""Named layouts (amplifier.layout): indices, counts and names derive from one table of rows.

The plant's states, parameters and outputs are declared once (amplifier/plant.py); these
tests hold the derived facts to the table, :func:`amplifier.plant.make_params` to its
contract, and show that a table extended by rows (the rod-side chamber of a double-acting
actuator, without its physics) gives consistent indices, counts and names.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from amplifier import assemble, plant, scenario
from amplifier.layout import Layout, Row
from model_arrays import model_arrays

LAYOUTS = {"state": plant.STATES, "parameter": plant.PARAMS, "output": plant.OUTPUTS}

# rows a double-acting actuator would add (docs in amplifier/plant.py): states and outputs
# of the rod-side chamber go right after the cap side's, its parameters at the end
ROD_STATES = [Row("m_extra", "kg", "air mass in the rod-side chamber"),
              Row("T_extra", "K", "air temperature in the rod-side chamber")]
ROD_PARAMS = [Row("A_extra", "m^2", "rod-side piston area"),
              Row("L0_extra", "m", "rod-side dead length"),
              Row("heat_K_extra", "W/K", "rod-side heat coefficient", 0.0)]
ROD_OUTPUTS = [Row("p_extra", "Pa", "rod-side pressure"),
               Row("mdot_in_rod", "kg/s", "mass flow into the rod side")]


def _index_constants(prefix: str) -> dict[str, int]:
    return {k: v for k, v in vars(plant).items() if k.startswith(prefix) and type(v) is int}


@pytest.mark.parametrize("kind", sorted(LAYOUTS))
def test_derived_facts_follow_the_table(kind):
    lay = LAYOUTS[kind]
    rows = lay.rows
    assert lay.count == len(rows) == len(lay) > 0
    assert lay.names == tuple(r.name for r in rows)
    assert lay.units == tuple(r.unit for r in rows)
    assert len(set(lay.names)) == lay.count
    assert [lay.index(n) for n in lay.names] == list(range(lay.count))
    assert all(r.unit and r.meaning for r in rows)


def test_plant_module_tuples_are_the_tables():
    assert (plant.N_STATES, plant.STATE_NAMES, plant.STATE_UNITS) == (
        plant.STATES.count, plant.STATES.names, plant.STATES.units)
    assert (plant.N_PARAMS, plant.PARAM_NAMES, plant.PARAM_UNITS) == (
        plant.PARAMS.count, plant.PARAMS.names, plant.PARAMS.units)
    assert (plant.N_OUTPUTS, plant.OUTPUT_NAMES, plant.OUTPUT_UNITS) == (
        plant.OUTPUTS.count, plant.OUTPUTS.names, plant.OUTPUTS.units)


@pytest.mark.parametrize("prefix, layout", [("P_", plant.PARAMS), ("O_", plant.OUTPUTS)])
def test_index_constants_cover_each_row_once(prefix, layout):
    consts = _index_constants(prefix)
    assert sorted(consts.values()) == list(range(layout.count)), consts


def test_state_constants_name_their_rows():
    pairs = {"x": plant.X, "v": plant.V, "m": plant.M, "T": plant.TEMP, "a": plant.SPOOL,
             "supplied": plant.SUPPLIED, "mech": plant.MECH, "flow": plant.FLOW,
             "heat": plant.HEAT, "air_in": plant.AIR_IN, "friction": plant.FRICTION,
             "heat_in": plant.HEAT_IN, "human_work": plant.HUMAN_WORK,
             "stop_work": plant.STOP_WORK}
    assert {n: plant.STATES.index(n) for n in pairs} == pairs
    assert sorted(pairs.values()) == list(range(plant.N_STATES_SINGLE))
    rod = {"m2": plant.M2, "T2": plant.TEMP2, "a2": plant.SPOOL2,  # appended (§10)
           "mech2": plant.MECH2, "flow2": plant.FLOW2, "heat2": plant.HEAT2}
    assert {n: plant.STATES.index(n) for n in rod} == rod
    assert sorted({**pairs, **rod}.values()) == list(range(plant.N_STATES))


def test_index_constants_are_plain_ints():
    # numba folds module-level ints into the kernels as literals
    for name, value in {**_index_constants("P_"), **_index_constants("O_"),
                        "X": plant.X, "HEAT_IN": plant.HEAT_IN}.items():
        assert type(value) is int, name


def _required() -> dict[str, float]:
    return {r.name: float(i + 1) for i, r in enumerate(plant.PARAMS.rows) if r.required}


def test_make_params_fills_defaults_and_keeps_given_values():
    P = plant.make_params(**_required())
    assert P.shape == (plant.N_PARAMS,) and P.dtype == np.float64
    for i, r in enumerate(plant.PARAMS.rows):
        assert P[i] == (float(i + 1) if r.required else r.default), r.name


def test_make_params_names_every_missing_and_unknown_parameter():
    given_ = _required()
    del given_["R"], given_["Mp"]
    given_["bogus"] = 1.0
    with pytest.raises(TypeError) as err:
        plant.make_params(**given_)
    msg = str(err.value)
    assert "missing required parameter(s): R, Mp" in msg
    assert "unknown parameter(s): bogus" in msg


def test_make_params_rejects_a_value_that_is_not_a_number():
    with pytest.raises(ValueError, match=r"parameter ps \(Pa\): expected a number"):
        plant.make_params(**{**_required(), "ps": None})


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=plant.N_PARAMS,
                max_size=plant.N_PARAMS))
def test_make_params_and_named_view_round_trip(values):
    named = dict(zip(plant.PARAM_NAMES, values))
    P = plant.make_params(**named)
    np.testing.assert_array_equal(P, values)
    view = plant.PARAMS.view(P)
    assert {n: float(view[n]) for n in plant.PARAM_NAMES} == named
    assert all(getattr(view, n) == named[n] for n in plant.PARAM_NAMES)


def test_named_view_reads_columns_and_writes_through():
    Y = np.arange(3.0 * plant.N_STATES).reshape(3, plant.N_STATES)
    v = plant.STATES.view(Y)
    np.testing.assert_array_equal(v.T, Y[:, plant.TEMP])
    v.x = -1.0
    assert np.all(Y[:, plant.X] == -1.0)
    y = plant.STATES.view(Y[0])
    assert type(y.m) is np.float64 and y.m == Y[0, plant.M]
    with pytest.raises(AttributeError, match="no state named 'bogus'"):
        _ = v.bogus
    with pytest.raises(ValueError, match=f"must have {plant.N_STATES} entries"):
        plant.STATES.view(np.zeros(plant.N_STATES + 1))


def test_frozen_tables_and_bad_rows_are_refused():
    with pytest.raises(RuntimeError, match="frozen"):
        plant.STATES.add("m_extra", "kg", "rod-side mass")
    lay = Layout("state")
    lay.add("x", "m", "position")
    for bad in (Row("x", "m", "twice"), Row("not a name", "m", "?"), Row("y", "", "no unit"),
                Row("lambda", "1", "a keyword"), Row("as_dict", "1", "reserved")):
        with pytest.raises(ValueError):
            lay.add(bad.name, bad.unit, bad.meaning)


@pytest.mark.parametrize("base, extra, after", [
    (plant.STATES, ROD_STATES, "T"),
    (plant.PARAMS, ROD_PARAMS, None),
    (plant.OUTPUTS, ROD_OUTPUTS, "p"),
])
def test_a_table_extended_by_rows_stays_consistent(base, extra, after):
    ext = base.extended(extra, after=after)
    k = len(extra)
    at = base.count if after is None else base.index(after) + 1
    assert ext.count == base.count + k
    assert ext.names == base.names[:at] + tuple(r.name for r in extra) + base.names[at:]
    assert ext.units == base.units[:at] + tuple(r.unit for r in extra) + base.units[at:]
    for j, r in enumerate(extra):
        assert ext.index(r.name) == at + j
    for i, name in enumerate(base.names):  # rows behind the insertion move up by k
        assert ext.index(name) == (i if i < at else i + k)
    assert len(set(ext.names)) == ext.count
    assert base.count == len(base.rows) and extra[0].name not in base  # the original stays
    with pytest.raises(RuntimeError, match="frozen"):
        ext.add("more", "1", "no more rows after extended()")


def test_extended_parameter_table_requires_its_new_rows():
    ext = plant.PARAMS.extended(ROD_PARAMS)
    with pytest.raises(TypeError, match=r"missing required parameter\(s\): A_extra, L0_extra$"):
        ext.make(**_required())
    P = ext.make(**_required(), A_extra=1e-3, L0_extra=0.02)
    named = ext.view(P)
    assert (named.A_extra, named.L0_extra, named.heat_K_extra) == (1e-3, 0.02, 0.0)
    # the single-chamber part of the array is the single-chamber table's
    np.testing.assert_array_equal(P[:plant.N_PARAMS], plant.make_params(**_required()))


def test_a_name_added_twice_by_extension_is_refused():
    with pytest.raises(ValueError, match="declared twice"):
        plant.STATES.extended([Row("m", "kg", "a second 'm'")])


def test_assembly_fills_the_named_parameters_from_the_scenario():
    s = scenario.load("paper-sinusoid")
    model = assemble.plant_model(s, rho=2.5)
    p = model.named
    assert (p.ps, p.patm, p.T0, p.Mp, p.rho) == (s.supply.p, s.ambient.p, s.ambient.T,
                                                 s.load.mass, 2.5)
    assert p.A1 == pytest.approx(math.pi * s.actuator.bore ** 2 / 4.0, rel=1e-15)
    assert model.p("stroke") == model.p(plant.P_STROKE) == s.actuator.stroke
    assert np.all(np.isfinite(model.params))


def test_model_arrays_helper_builds_through_make_params():
    P, _, _ = model_arrays(1, 0, 0.0, 0, "sine", ["free"], 0.0)
    assert P.shape == (plant.N_PARAMS,)
    assert plant.PARAMS.view(P).human_K == 2000.0


def test_make_params_signature_lists_every_row():
    import inspect

    sig = inspect.signature(plant.make_params).parameters
    assert tuple(sig) == plant.PARAM_NAMES
    for r in plant.PARAMS.rows:
        assert (sig[r.name].default is inspect.Parameter.empty) == r.required, r.name
