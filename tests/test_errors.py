"""Bad input: every error is a ValueError naming the parameter (as spelled in Python) and the value."""

import math
import re

import numpy as np
import pytest

import granular as gr


def assert_names(error: pytest.ExceptionInfo, name: str, value: str) -> None:
    message = str(error.value)
    assert isinstance(error.value, ValueError) and isinstance(error.value, gr.SceneError)
    assert re.search(rf"\b{re.escape(name)}\b", message), message
    assert value.lower() in message.lower(), message


LAYER_CASES = [
    ("restitution", 1.5, "1.5"),
    ("restitution", -0.1, "-0.1"),
    ("friction", -1.0, "-1"),
    ("depth", 0.0, "0"),
    ("depth", -2.0, "-2"),
    ("gamma", -1.0, "-1"),
    ("f_star", 0.0, "0"),
    ("f_star", -0.3, "-0.3"),
    ("beta0", 2.0, "2"),
    ("beta0", -1.5, "-1.5"),
    ("lx", 1.0, "1"),
    ("ly", 2.0, "2"),
    ("lx", -10.0, "-10"),
]


@pytest.mark.parametrize("name, value, text", LAYER_CASES)
def test_vibrated_layer_parameter_out_of_range(name, value, text):
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(**{name: value})
    assert_names(error, name, f"{name} = {text}")


@pytest.mark.parametrize("name", ["lx", "ly", "depth", "gamma", "f_star", "restitution", "friction", "beta0"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_vibrated_layer_parameter_not_finite(name, value):
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(**{name: value})
    assert_names(error, name, f"{name} = {'NaN' if math.isnan(value) else 'inf'}")


@pytest.mark.parametrize("name, value", [("gamma", "3"), ("seed", -1), ("seed", 1.5), ("depth", None)])
def test_vibrated_layer_parameter_wrong_type(name, value):
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(**{name: value})
    assert_names(error, name, repr(value) if not isinstance(value, int) else str(value))


@pytest.mark.parametrize(
    "kwargs, name, text",
    [
        ({"packing_fraction": 0.9}, "packing_fraction", "0.9"),
        ({"packing_fraction": math.nan}, "packing_fraction", "NaN"),
        ({"packing_fraction": 0.0}, "packing_fraction", "0"),
        ({"packing_fraction": -0.2}, "packing_fraction", "-0.2"),
        ({"n": 1}, "n", "1"),
        ({"n": -5}, "n", "-5"),
        ({"n": 2.5}, "n", "2.5"),
        ({"seed": -1}, "seed", "-1"),
    ],
)
def test_elastic_gas_bad_parameters(kwargs, name, text):
    with pytest.raises(ValueError) as error:
        gr.Scene.elastic_gas(**kwargs)
    assert_names(error, name, f"{name} = {text}")


def test_too_dense_for_the_lattice_names_packing_fraction():
    with pytest.raises(ValueError) as error:
        gr.Scene.elastic_gas(n=501, packing_fraction=0.6)
    assert_names(error, "packing_fraction", "0.6")


def test_overlapping_positions():
    positions = [[2.0, 2.0, 2.0], [2.5, 2.0, 2.0], [5.0, 5.0, 5.0]]
    with pytest.raises(ValueError) as error:
        gr.Scene.elastic_gas(n=256, packing_fraction=0.1, positions=positions)
    assert_names(error, "positions", "overlap")
    assert "grains 0 and 1" in str(error.value) and "5.000e-1" in str(error.value)
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(lx=6, ly=6, depth=1, positions=[[1.0, 1.0, 1.0], [1.0, 1.0, 1.2]])
    assert_names(error, "positions", "overlap")


def test_positions_outside_the_container():
    side = gr.Scene.elastic_gas(n=256, packing_fraction=0.1).box_size[0]
    with pytest.raises(ValueError) as error:
        gr.Scene.elastic_gas(n=256, packing_fraction=0.1, positions=[[side + 1.0, 1.0, 1.0]])
    assert_names(error, "positions", "outside")
    assert f"{side + 1.0}" in str(error.value)
    with pytest.raises(ValueError) as error:
        gr.Scene.elastic_gas(n=256, packing_fraction=0.1, positions=[[-0.5, 1.0, 1.0]])
    assert_names(error, "positions", "-0.5")
    # below the plate
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(lx=6, ly=6, depth=1, gamma=0.0, positions=[[1.0, 1.0, 0.3]])
    assert_names(error, "positions", "plate")
    assert "0.3" in str(error.value)
    # outside a periodic side of the layer
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(lx=6, ly=6, depth=1, positions=[[7.0, 1.0, 5.0]])
    assert_names(error, "positions", "7.0")


@pytest.mark.parametrize(
    "positions, text",
    [
        (np.zeros((4, 2)), "(4, 2)"),
        (np.zeros(3), "(3,)"),
        (np.zeros((2, 3, 1)), "(2, 3, 1)"),
        (np.zeros((0, 3)), "(0, 3)"),
        ([[1.0, 2.0, math.nan]], "nan"),
        ([[1.0, 2.0, math.inf]], "inf"),
        ([["a", "b", "c"]], "positions"),
        ([[1.0, 2.0], [1.0, 2.0, 3.0]], "positions"),
    ],
)
def test_positions_wrong_shape_or_values(positions, text):
    for build in (lambda: gr.Scene.elastic_gas(n=256, packing_fraction=0.1, positions=positions),
                  lambda: gr.Scene.vibrated_layer(lx=6, ly=6, depth=1, positions=positions),
                  lambda: gr.Scene.elastic_gas(n=256, packing_fraction=0.1).with_grains(positions)):
        with pytest.raises(ValueError) as error:
            build()
        assert_names(error, "positions", text)


def test_velocities_wrong_shape_or_values():
    positions = [[1.0, 1.0, 1.0], [3.0, 3.0, 3.0]]
    cases = [(np.zeros((3, 3)), "(3, 3)"), (np.zeros((2, 2)), "(2, 2)"), ([[0, 0, 0], [0, math.nan, 0]], "nan")]
    for velocities, text in cases:
        with pytest.raises(ValueError) as error:
            gr.Scene.elastic_gas(n=256, packing_fraction=0.1, positions=positions, velocities=velocities)
        assert_names(error, "velocities", text)
    with pytest.raises(ValueError) as error:
        gr.Scene.elastic_gas(n=256, packing_fraction=0.1, velocities=np.zeros((256, 3)))
    assert_names(error, "velocities", "without positions")


def test_bad_input_builds_nothing():
    # a failed build leaves no half-built scene behind: the next good one is unaffected
    with pytest.raises(ValueError):
        gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, restitution=2.0)
    a = gr.Scene.vibrated_layer(lx=12, ly=4, depth=3)
    b = gr.Scene.vibrated_layer(lx=12, ly=4, depth=3)
    assert a == b


def test_native_layer_rejects_non_float64_arrays():
    native = gr.Scene.elastic_gas(n=256, packing_fraction=0.1).native
    with pytest.raises((TypeError, ValueError)):
        native.with_grains(np.zeros((2, 3), dtype=np.int64))
    with pytest.raises(ValueError, match="positions"):
        native.with_grains(np.zeros((2, 4)))


def test_a_misspelt_field_of_a_scene_text_is_refused_by_name():
    text = gr.Scene.heated_gas(n=200, packing_fraction=0.1, restitution=0.8, seed=1).to_toml()
    with pytest.raises(gr.SceneError, match="heatng"):
        gr.Scene.from_toml(text.replace("[heating]", "[heatng]", 1))


@pytest.mark.parametrize("change, name", [
    ({"cycle": 1, "gamma": 1e10}, "drive.amplitude"),
    ({"cycle": 1, "frequency": 1e300}, "drive.frequency"),
])
def test_a_schedule_that_would_leave_an_impossible_drive_is_refused_before_running(change, name):
    layer = gr.Scene.vibrated_layer(lx=6, ly=6, depth=1)
    with pytest.raises(gr.SceneError, match=re.escape(name)):
        layer.with_schedule([change])


def test_a_cylinder_too_narrow_for_the_starting_lattice_names_its_diameter():
    with pytest.raises(gr.SceneError) as error:
        gr.Scene.vibrated_layer(container="cylinder", diameter=3.0, depth=1)
    assert_names(error, "diameter", "3")


def test_a_species_too_large_for_its_mass_names_its_diameter():
    with pytest.raises(gr.SceneError) as error:
        gr.Species(1e300)
    assert_names(error, "diameter", "1e+300")


@pytest.mark.parametrize("preset", [gr.Scene.free_cooling, gr.Scene.heated_gas])
def test_a_gas_preset_given_no_restitution_names_it(preset):
    with pytest.raises(gr.SceneError) as error:
        preset(n=32, restitution=None)
    assert_names(error, "restitution", "None")
