"""Scenes from Python: the presets, the builders (schedule, materials, heating, collapse
protection), their read-back, their bad input, and the kinetic-theory references.

Units: σ = m = g = 1.
"""

import math
import re

import numpy as np
import pytest

import granular as gr
from granular import theory

EVENTS = 4000


def assert_names(error: pytest.ExceptionInfo, name: str, value: str) -> None:
    """The error is a SceneError whose message names the field and the value."""
    message = str(error.value)
    assert isinstance(error.value, ValueError) and isinstance(error.value, gr.SceneError), message
    assert re.search(rf"(?<![\w.\[]){re.escape(name)}(?![\w(])", message), message
    assert value.lower() in message.lower(), message


def cylinder(**kwargs):
    return gr.Scene.vibrated_layer(container="cylinder", diameter=10, depth=2, seed=4, **kwargs)


MIXTURE = dict(lx=12, ly=6, depth=2, species=[gr.Species(1.0), gr.Species(1.4, density=0.5)],
               composition=[0.75, 0.25], seed=5)

PRESETS = {
    "elastic_gas": lambda: gr.Scene.elastic_gas(n=256, packing_fraction=0.2, seed=2),
    "free_cooling": lambda: gr.Scene.free_cooling(n=256, packing_fraction=0.1, restitution=0.8, seed=2),
    "heated_gas": lambda: gr.Scene.heated_gas(n=256, seed=2),
    "vibrated_layer": lambda: gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, seed=2),
    "walled_box": lambda: gr.Scene.vibrated_layer(lx=10, ly=5, depth=2, periodic=(False, True), seed=3),
    "cylinder": lambda: cylinder(subharmonic=0.02, phase=1.0),
    "mixture": lambda: gr.Scene.vibrated_layer(**MIXTURE),
    "scheduled": lambda: gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, gamma=2.5, subharmonic=0.01).with_schedule(
        gr.gamma_ramp(2.5, 3.0, 0.25, every_cycles=1) + [gr.Change(5, 0.5, modulation=(0.5, 0.02))]),
    "materials": lambda: gr.Scene.vibrated_layer(**MIXTURE).with_materials(
        pairs={(0, 1): {"restitution": 0.5, "friction": 0.2, "beta0": 0.0}},
        walls={1: {"restitution": 0.9, "law": "velocity_dependent", "crossover_velocity": 2.0}}),
    "heated_by_hand": lambda: gr.Scene.free_cooling(n=256, packing_fraction=0.1).with_heating(
        0.05, kick_interval=0.2, pairs=3).with_collapse(contact_time=1e-6, tc_model=False),
}


# ------------------------------------------------------------------------------------ presets


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_runs_without_overlap_and_round_trips(name):
    scene = PRESETS[name]()
    assert gr.Scene.from_toml(scene.to_toml()) == scene
    assert gr.Scene.from_json(scene.to_json()) == scene
    sim = gr.Simulation(scene)
    sim.run(events=EVENTS)
    assert sim.counters["events"] == EVENTS
    assert sim.largest_overlap()[0] < 1e-9
    d = sim.diagnostics
    assert d["largest_pair_overlap"] < 1e-9 and d["largest_wall_overlap"] < 1e-9
    if scene.has_plate:
        assert sim.largest_plate_overlap() < 1e-9


def test_gas_presets():
    cooling = gr.Scene.free_cooling(4000)
    assert cooling.n == 4000 and cooling.packing_fraction == pytest.approx(0.0429)
    assert cooling.grain_grain == {"restitution": 0.9, "law": "constant", "crossover_velocity": None,
                                   "friction": 0.0, "beta0": -1.0, "smooth": True}
    assert cooling.heating is None and cooling.gravity == 0.0 and not cooling.is_rough
    assert cooling.collapse == {"contact_time": 1e-5, "tc_model": True, "resting_lift": True}
    heated = gr.Scene.heated_gas(n=500, packing_fraction=0.1, restitution=0.8, seed=3)
    e, phi = 0.8, 0.1
    balance = (1 - e * e) * (1 + 3 * theory.sonine_a2_heated(e) / 16) / 3 * theory.enskog_collision_frequency(phi)
    assert heated.heating == {"strength": pytest.approx(balance, rel=1e-14), "kick_interval": None, "pairs": 1}
    assert heated.parameters == {"preset": "heated_gas", "n": 500, "packing_fraction": 0.1,
                                 "restitution": 0.8, "seed": 3}
    assert "heating F=" in repr(heated)
    assert gr.Scene.free_cooling(256, positions=[[1.0, 1.0, 1.0]]).n == 1


def test_heated_gas_keeps_zero_momentum():
    scene = gr.Scene.heated_gas(n=500, packing_fraction=0.1, restitution=0.8, seed=7)
    sim = gr.Simulation(scene)
    assert np.linalg.norm(sim.momentum()) < 1e-12 * math.sqrt(scene.n)
    sim.run(events=20_000)
    assert sim.counters["kicks"] > 100
    assert np.linalg.norm(sim.momentum()) < 1e-12 * math.sqrt(scene.n)


def test_cylinder_grains_stay_inside():
    scene = cylinder(walls_shake=True)
    diameter = 10.0
    assert scene.container == "cylinder" and scene.walls_shake
    assert scene.periodic == (False, False, False)
    assert scene.box_size[:2] == (diameter, diameter)
    assert scene.n == round(2 * math.pi / 4 * diameter**2)
    assert scene.depth == 2 and scene.with_grains(scene.positions).depth == pytest.approx(2, rel=0.01)
    sim = gr.Simulation(scene)
    sim.run(cycles=2)
    assert sim.counters["wall_collisions"] > 0
    snap = sim.snapshot()
    assert snap.box_size[:2] == (diameter, diameter)
    radius = diameter / 2
    centre = np.array([radius, radius])  # the axis stands at the centre of the bounding square
    off_axis = np.linalg.norm(snap.positions[:, :2] - centre, axis=1)
    assert np.all(off_axis <= radius - snap.diameters / 2 + 1e-9)
    assert np.all(snap.positions[:, 2] - snap.diameters / 2 >= snap.plate_height - 1e-9)


def test_vibrated_layer_drive_and_walls():
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, subharmonic=0.01, phase=math.pi / 2)
    assert scene.subharmonic == pytest.approx(0.01)
    assert scene.phase_shift == math.pi / 2
    drive = scene.drive
    assert drive["subharmonic_amplitude"] == pytest.approx(0.01 * drive["amplitude"])
    assert drive["frequency"] == scene.frequency and drive["modulation"] is None
    assert "A₂/A=0.01" in repr(scene)
    assert scene.container == "box" and not scene.walls_shake  # periodic sides: nothing to shake
    walled = gr.Scene.vibrated_layer(lx=10, ly=5, depth=2, periodic=(False, True))
    assert walled.periodic == (False, True, False) and walled.walls_shake
    still = gr.Scene.vibrated_layer(lx=10, ly=5, depth=2, periodic=(False, False), walls_shake=False)
    assert not still.walls_shake
    gas = gr.Scene.elastic_gas(n=256, packing_fraction=0.1)
    assert gas.drive is None and gas.subharmonic is None and gas.phase_shift is None
    assert gr.Simulation(gas).drive is None


def test_species_and_composition():
    scene = gr.Scene.vibrated_layer(**MIXTURE)
    assert scene.species == [{"diameter": 1.0, "mass": 1.0, "inertia_factor": 0.4},
                             {"diameter": 1.4, "mass": pytest.approx(0.5 * 1.4**3), "inertia_factor": 0.4}]
    kinds = scene.native.grain_species()
    assert np.bincount(kinds).tolist() == [round(0.75 * scene.n), round(0.25 * scene.n)]
    # mean cubed diameter sets the number of grains
    assert scene.n == round(2 * 12 * 6 / (0.75 + 0.25 * 1.4**3))
    snap = gr.Simulation(scene).snapshot()
    assert set(snap.diameters.tolist()) == {1.0, 1.4}
    # the species dicts a scene gives back build the same scene
    again = gr.Scene.vibrated_layer(**{**MIXTURE, "species": scene.species})
    assert again == scene
    assert gr.Species(2.0).mass == 8.0 and gr.Species(2.0, density=0.25).mass == 2.0
    assert gr.Species(2.0, mass=3.0).density == 3.0 / 8.0
    assert gr.Species(1.0) == gr.Species(1.0, mass=1.0, inertia_factor=0.4)
    single = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, species=[{"diameter": 1.2, "density": 2.0}])
    assert single.species == [{"diameter": 1.2, "mass": pytest.approx(2 * 1.2**3), "inertia_factor": 0.4}]


# ------------------------------------------------------------------------------------ builders


def test_gamma_ramp_schedule_is_applied():
    ramp = gr.gamma_ramp(2.0, 3.0, 0.5, every_cycles=2, back=True)
    assert [(c.cycle, c.phase, c.setting, c.value) for c in ramp] == [
        (2, 0.0, "gamma", 2.5), (4, 0.0, "gamma", 3.0), (6, 0.0, "gamma", 2.5), (8, 0.0, "gamma", 2.0)]
    assert len(gr.gamma_ramp(2.0, 3.0, 0.5, every_cycles=2, back=False)) == 2
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, gamma=2.0).with_schedule(ramp)
    assert scene.schedule == ramp and "schedule=4 changes" in repr(scene)
    sim = gr.Simulation(scene)
    sim.run(cycles=5)
    assert sim.counters["schedule_changes"] == 2
    assert sim.drive["gamma"] == pytest.approx(3.0)
    sim.run(cycles=4)
    assert sim.counters["schedule_changes"] == len(ramp)
    assert sim.drive["gamma"] == pytest.approx(2.0)
    assert sim.diagnostics["largest_plate_jump"] < 1e-9
    assert sim.largest_overlap()[0] < 1e-9


def test_schedule_forms_and_read_back():
    material = {"restitution": 0.6, "friction": 0.3, "beta0": 0.1, "law": "velocity_dependent"}
    changes = [
        gr.Change(0, modulation={"depth": 0.4, "frequency": 0.01}),
        {"cycle": 1, "phase": 0.25, "friction": 0.0},
        gr.Change(2, 0.5, subharmonic_amplitude=0.02),
        {"cycle": 2, "phase": 0.75, "phase_shift": 1.5},
        gr.Change(3, frequency=0.2),
        gr.Change(4, restitution=0.8),
        gr.Change(5, grain_grain=material),
        gr.Change(5, 0.5, grain_wall={"restitution": 0.9}),
    ]
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2).with_schedule(changes)
    back = scene.schedule
    assert [c.as_dict() if isinstance(c, gr.Change) else c for c in changes] == [c.as_dict() for c in back]
    assert back[6].value == {"restitution": 0.6, "law": "velocity_dependent", "crossover_velocity": 1.0,
                             "friction": 0.3, "beta0": 0.1}
    assert back[0] == gr.Change(0, 0.0, modulation=(0.4, 0.01))
    assert repr(back[4]) == "Change(3, 0.0, frequency=0.2)"
    assert gr.Scene.from_toml(scene.to_toml()).schedule == back
    assert scene.with_schedule([]).schedule == []
    # the schedule takes effect during the run
    sim = gr.Simulation(scene)
    sim.run(cycles=0.5)
    assert sim.drive["modulation"] == {"depth": 0.4, "frequency": 0.01}
    assert sim.material(0, 0)["friction"] == 0.5
    sim.run(cycles=1)
    assert sim.material(0, 0)["friction"] == 0.0 and sim.wall_material(0)["friction"] == 0.0
    assert sim.counters["schedule_changes"] == 2


def test_materials_per_species():
    base = gr.Scene.vibrated_layer(**{**MIXTURE, "friction": 0.0})
    assert not base.is_rough and base.pair_materials == {} and base.wall_materials == {}
    pair = {"restitution": 0.5, "friction": 0.2, "beta0": 0.0}
    scene = base.with_materials(pairs={(0, 1): pair}, walls={1: {"restitution": 0.95}})
    assert scene.is_rough  # friction between species 0 and 1 makes the scene rough
    assert scene.material(1, 0) == {**pair, "law": "constant", "crossover_velocity": None, "smooth": False}
    assert scene.material(0, 0) == base.grain_grain and scene.material(1, 1) == base.grain_grain
    assert scene.wall_material(1)["restitution"] == 0.95 and scene.wall_material(0) == base.grain_wall
    assert set(scene.pair_materials) == {(0, 1)} and set(scene.wall_materials) == {1}
    assert "overrides=2" in repr(scene)
    sim = gr.Simulation(scene)
    assert sim.material(0, 1) == scene.material(0, 1) and sim.wall_material(1) == scene.wall_material(1)
    # what is not given stays; {} removes overrides; returned dicts are accepted back
    plain = scene.with_materials(grain_grain=scene.grain_grain, pairs={}, walls={})
    assert plain.pair_materials == {} and plain.wall_materials == {} and plain.grain_grain == base.grain_grain
    assert gr.Scene.from_toml(scene.to_toml()) == scene
    stiff = base.with_materials(grain_wall={"restitution": 1.0})
    assert stiff.grain_wall["restitution"] == 1.0 and stiff.grain_grain == base.grain_grain


def test_heating_and_collapse_builders():
    gas = gr.Scene.free_cooling(n=256, packing_fraction=0.1)
    heated = gas.with_heating(0.1, kick_interval=0.5, pairs=4)
    assert heated.heating == {"strength": 0.1, "kick_interval": 0.5, "pairs": 4}
    assert heated.with_heating(None).heating is None and gas.heating is None  # scenes are immutable
    sim = gr.Simulation(heated)
    sim.run(time=2.0)
    assert sim.counters["kicks"] > 0
    protected = gas.with_collapse(contact_time=1e-4, tc_model=False)
    assert protected.collapse == {"contact_time": 1e-4, "tc_model": False, "resting_lift": True}
    assert protected.contact_time == 1e-4
    assert protected.with_collapse(resting_lift=False).collapse["contact_time"] == 1e-4


def test_simulation_counters_and_diagnostics_keys(layer_scene):
    sim = gr.Simulation(layer_scene)
    assert {"kicks", "schedule_changes"} <= set(sim.counters)
    assert "largest_plate_jump" in sim.diagnostics
    drive = sim.drive
    assert set(drive) == {"amplitude", "frequency", "gamma", "subharmonic_amplitude", "phase_shift", "modulation"}
    assert drive == layer_scene.drive


# ------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "kwargs, name, text",
    [
        ({"container": "sphere"}, "container", '"sphere"'),
        ({"container": 3}, "container", "3"),
        ({"container": "cylinder", "diameter": -4.0}, "diameter", "-4"),
        ({"container": "cylinder", "diameter": math.nan}, "diameter", "NaN"),
        ({"container": "cylinder", "diameter": 2.0}, "diameter", "2"),
        ({"container": "cylinder"}, "diameter", "None"),
        ({"diameter": 10.0}, "diameter", "10"),
        ({"container": "cylinder", "diameter": 10.0, "periodic": (True, False)}, "periodic", "(True, False)"),
        ({"periodic": "xy"}, "periodic", "'xy'"),
        ({"periodic": (1, 0)}, "periodic[0]", "1"),
        ({"walls_shake": "yes"}, "walls_shake", "'yes'"),
        ({"subharmonic": -0.1}, "subharmonic", "-0.1"),
        ({"subharmonic": math.inf}, "subharmonic", "inf"),
        ({"phase": math.nan}, "phase", "NaN"),
        ({"phase": "1"}, "phase", "'1'"),
        ({"species": [{"diameter": -1.0}]}, "species[0].diameter", "-1"),
        ({"species": [{"diameter": 1.0, "mass": 0.0}]}, "species[0].mass", "0"),
        ({"species": [{"diameter": 1.0, "inertia_factor": 1.5}]}, "species[0].inertia_factor", "1.5"),
        ({"species": [{"diameter": 1.0, "density": -2.0}]}, "species[0].density", "-2"),
        ({"species": [{"diameter": 1.0, "mass": 1.0, "density": 1.0}]}, "species[0].density", "1.0"),
        ({"species": [{"diameter": 1.0, "colour": "red"}]}, "species[0].colour", "'red'"),
        ({"species": [1.0]}, "species[0]", "1.0"),
        ({"species": 1.0}, "species", "1.0"),
        ({"species": [gr.Species(1.0), gr.Species(1.5)], "composition": [0.5, 0.6]}, "composition", "[0.5, 0.6]"),
        ({"species": [gr.Species(1.0), gr.Species(1.5)], "composition": [1.0]}, "composition", "[1.0]"),
        ({"species": [gr.Species(1.0), gr.Species(1.5)]}, "composition", "[]"),
        ({"species": [gr.Species(1.0), gr.Species(1.5)], "composition": [1.5, -0.5]}, "composition[0]", "1.5"),
        ({"composition": [0.5, 0.5]}, "composition", "[0.5, 0.5]"),
        ({"composition": ["a"]}, "composition[0]", "'a'"),
    ],
)
def test_vibrated_layer_bad_new_arguments(kwargs, name, text):
    with pytest.raises(ValueError) as error:
        gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, **kwargs)
    assert_names(error, name, text)


@pytest.mark.parametrize(
    "changes, name, text",
    [
        ([gr.Change(2, 1.0, gamma=3.0)], "schedule[0].phase", "1"),
        ([{"cycle": 2, "phase": -0.25, "gamma": 3.0}], "schedule[0].phase", "-0.25"),
        ([gr.Change(2, math.nan, gamma=3.0)], "schedule[0].phase", "NaN"),
        ([gr.Change(4, gamma=3.0), gr.Change(2, gamma=3.5)], "schedule[1].cycle", "2"),
        ([gr.Change(2, 0.5, gamma=3.0), gr.Change(2, 0.25, gamma=3.5)], "schedule[1].cycle", "2.25"),
        ([gr.Change(1, gamma=-1.0)], "schedule[0].set.gamma", "-1"),
        ([gr.Change(1, frequency=0.0)], "schedule[0].set.frequency", "0"),
        ([gr.Change(1, restitution=1.5)], "schedule[0].set.restitution", "1.5"),
        ([gr.Change(1, modulation=(-0.1, 0.01))], "schedule[0].set.modulation.depth", "-0.1"),
        ([gr.Change(1, grain_wall={"restitution": 2.0})], "schedule[0].set.grain_wall.restitution", "2"),
        ([{"cycle": -1, "gamma": 3.0}], "schedule[0].cycle", "-1"),
        ([{"cycle": 1, "gamma": 3.0, "friction": 0.1}], "schedule[0]", "gamma, friction"),
        ([{"phase": 0.5, "gamma": 3.0}], "schedule[0]", "cycle"),
        ([{"cycle": 1, "modulation": {"depth": 0.1}}], "schedule[0].modulation", "{'depth': 0.1}"),
        ([{"cycle": 1, "phase": "half", "gamma": 3.0}], "schedule[0].phase", "'half'"),
        ([{"cycle": 1, "grain_grain": {"restitution": 0.5, "friction": 0.1}}], "schedule[0].grain_grain.beta0", "None"),
        ([{"cycle": 1, "volume": 3.0}], "schedule[0].volume", "3.0"),
        ([3.0], "schedule[0]", "3.0"),
        (gr.Change(1, gamma=3.0), "schedule", "Change(1"),
    ],
)
def test_bad_schedules(changes, name, text):
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2)
    with pytest.raises(ValueError) as error:
        scene.with_schedule(changes)
    assert_names(error, name, text)


def test_bad_change_and_ramp_arguments():
    with pytest.raises(ValueError) as error:
        gr.Change(1)
    assert_names(error, "Change", "nothing")
    with pytest.raises(ValueError) as error:
        gr.Change(1, modulation=0.5)
    assert_names(error, "modulation", "0.5")
    with pytest.raises(ValueError) as error:
        gr.Change(1.5, gamma=3.0)
    assert_names(error, "cycle", "1.5")
    for args, name, text in [((-1.0, 3.0, 0.5, 2), "from", "-1"), ((2.0, 3.0, 0.0, 2), "step", "0"),
                             ((2.0, 3.0, 0.5, 0), "every_cycles", "0"), ((2.0, 2.0, 0.5, 1), "step", "0.5")]:
        with pytest.raises(ValueError) as error:
            gr.gamma_ramp(*args)
        assert_names(error, name, text)
    # a gas has no drive cycles to time changes by
    with pytest.raises(ValueError) as error:
        gr.Scene.heated_gas(n=256).with_schedule(gr.gamma_ramp(2.0, 3.0, 0.5, 2))
    assert_names(error, "schedule", "4 changes")


@pytest.mark.parametrize(
    "build, name, text",
    [
        (lambda s: s.with_heating(0.1), "gravity", "1"),
        (lambda s: gr.Scene.free_cooling(256).with_heating(-0.1), "heating.strength", "-0.1"),
        (lambda s: gr.Scene.free_cooling(256).with_heating(0.1, kick_interval=0.0), "heating.kick_interval", "0"),
        (lambda s: gr.Scene.free_cooling(256).with_heating(0.1, pairs=200), "heating.pairs", "200"),
        (lambda s: gr.Scene.free_cooling(256).with_heating("strong"), "strength", "'strong'"),
        (lambda s: s.with_collapse(contact_time=0.0), "collapse.contact_time", "0"),
        (lambda s: s.with_collapse(contact_time=-1e-5), "collapse.contact_time", "-0.00001"),
        (lambda s: s.with_collapse(tc_model=1), "tc_model", "1"),
        (lambda s: s.with_materials(grain_grain={"restitution": 1.2}), "grain_grain.restitution", "1.2"),
        (lambda s: s.with_materials(grain_wall={"friction": 0.1}), "grain_wall", "restitution"),
        (lambda s: s.with_materials(grain_grain={"restitution": 0.5, "friction": 0.3}), "grain_grain.beta0", "None"),
        (lambda s: s.with_materials(grain_grain={"restitution": 0.5, "law": "hertz"}), "grain_grain.law", '"hertz"'),
        (lambda s: s.with_materials(grain_grain={"restitution": 0.5, "crossover_velocity": 2.0}),
         "grain_grain.crossover_velocity", "2"),
        (lambda s: s.with_materials(grain_grain={"restitution": 0.5, "law": "velocity_dependent",
                                                 "crossover_velocity": -1.0}),
         "grain_grain.law.crossover_velocity", "-1"),
        (lambda s: s.with_materials(grain_grain={"restitution": 0.5, "hardness": 3}), "grain_grain.hardness", "3"),
        (lambda s: s.with_materials(grain_grain=0.5), "grain_grain", "0.5"),
        (lambda s: s.with_materials(pairs={(0, 2): {"restitution": 0.5}}), "pair_materials[0].species[1]", "2"),
        (lambda s: s.with_materials(pairs={(0, 1): {"restitution": -0.5}}), "pair_materials[0].material.restitution",
         "-0.5"),
        (lambda s: s.with_materials(pairs={0: {"restitution": 0.5}}), "pairs", "0"),
        (lambda s: s.with_materials(pairs={(0, -1): {"restitution": 0.5}}), "pairs[(0, -1)]", "-1"),
        (lambda s: s.with_materials(walls={5: {"restitution": 0.5}}), "wall_materials[0].species", "5"),
        (lambda s: s.with_materials(walls=[{"restitution": 0.5}]), "walls", "restitution"),
        (lambda s: s.material(0, 2), "b", "2"),
        (lambda s: s.wall_material(-1), "a", "-1"),
        (lambda s: gr.Simulation(s).material(3, 0), "a", "3"),
        (lambda s: gr.Simulation(s).wall_material(2), "a", "2"),
    ],
)
def test_bad_builder_arguments(build, name, text):
    scene = gr.Scene.vibrated_layer(**MIXTURE)
    with pytest.raises(ValueError) as error:
        build(scene)
    assert_names(error, name, text)


def test_friction_on_a_smooth_inertialess_species_is_refused():
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, friction=0.0,
                                    species=[gr.Species(1.0, inertia_factor=0.0)])
    with pytest.raises(ValueError) as error:
        scene.with_materials(grain_grain={"restitution": 0.7, "friction": 0.5, "beta0": 0.35})
    assert_names(error, "species[0].inertia_factor", "0")


# ------------------------------------------------------------------------------------ theory


def test_theory_references():
    assert theory.contact_value(0.0) == 1.0
    phi = 0.2
    assert theory.contact_value(phi) == pytest.approx((1 - phi / 2) / (1 - phi) ** 3, rel=1e-15)
    n = 6 * phi / math.pi
    nu = 4 * n * theory.contact_value(phi) * math.sqrt(math.pi * 2.0)
    assert theory.enskog_collision_frequency(phi, 2.0) == pytest.approx(nu, rel=1e-15)
    assert theory.enskog_collision_frequency(phi) == pytest.approx(nu / math.sqrt(2.0), rel=1e-15)
    assert theory.sonine_a2_heated(1.0) == 0.0 and theory.sonine_a2_cooling(1.0) == 0.0
    # a₂ changes sign at e = 1/√2, in both states
    assert theory.sonine_a2_heated(0.5) > 0 > theory.sonine_a2_heated(0.9)
    assert theory.sonine_a2_cooling(0.5) > 0 > theory.sonine_a2_cooling(0.9)
    e = np.linspace(0.0, 1.0, 5)
    a2 = theory.sonine_a2_cooling(e)
    assert isinstance(a2, np.ndarray) and a2.shape == (5,)
    assert a2[1] == theory.sonine_a2_cooling(0.25)
    assert isinstance(theory.contact_value(0.1), float)


@pytest.mark.parametrize(
    "call, name, text",
    [
        (lambda: theory.sonine_a2_heated(1.5), "restitution", "1.5"),
        (lambda: theory.sonine_a2_cooling([0.5, -0.1]), "restitution", "-0.1"),
        (lambda: theory.contact_value(1.0), "packing_fraction", "1.0"),
        (lambda: theory.enskog_collision_frequency(math.nan), "packing_fraction", "nan"),
        (lambda: theory.enskog_collision_frequency(0.1, -1.0), "temperature", "-1.0"),
    ],
)
def test_theory_bad_input(call, name, text):
    with pytest.raises(ValueError, match=re.escape(f"{name} = {text}")):
        call()
