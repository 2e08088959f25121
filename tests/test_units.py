"""SI and back, and the three parametrizations of the drive, against the seed's numbers."""

import math

import numpy as np
import pytest

import granular as gr
from granular.units import QUANTITIES, Drive, Units, drive_from_amplitude, drive_from_gamma, drive_from_vmax

G = 9.81


def test_bronze_scales_are_the_seeds():
    u = Units(diameter=165e-6)
    assert u.to_si(1.0, "time") == pytest.approx(4.10e-3, rel=2e-3)  # √(σ/g) ≈ 4.1 ms
    assert u.to_si(1.0, "velocity") == pytest.approx(0.04, rel=0.01)  # √(gσ) = 0.04 m/s (seed §6)
    assert u.to_si(1.0, "length") == 165e-6
    assert u.density == pytest.approx(8.9e3)
    assert u.mass == pytest.approx(8.9e3 * math.pi / 6 * 165e-6**3)


def test_scales_are_consistent():
    u = Units(diameter=650e-6, density=2.5e3, g=9.8)
    length, time, mass = u.scale("length"), u.scale("time"), u.scale("mass")
    assert u.scale("velocity") == pytest.approx(length / time)
    assert u.scale("acceleration") == pytest.approx(length / time**2)
    assert u.scale("frequency") == pytest.approx(1 / time) == u.scale("angular_velocity")
    assert u.scale("energy") == pytest.approx(mass * (length / time) ** 2)
    assert mass == pytest.approx(2.5e3 * math.pi / 6 * 650e-6**3)


@pytest.mark.parametrize("quantity", list(QUANTITIES))
def test_round_trips(quantity):
    u = Units(diameter=165e-6, density=5.5e3)
    values = np.array([0.0, 1e-3, 0.37, 12.5, 4e4])
    back = u.from_si(u.to_si(values, quantity), quantity)
    np.testing.assert_allclose(back, values, rtol=1e-15)
    assert isinstance(u.to_si(2.0, quantity), float)


def test_mass_or_density():
    by_mass = Units(diameter=1e-3, mass=2e-6)
    assert by_mass.mass == 2e-6
    assert Units(diameter=1e-3, density=by_mass.density).mass == pytest.approx(2e-6)
    with pytest.raises(ValueError, match="not both"):
        Units(density=5e3, mass=1e-9)
    with pytest.raises(ValueError, match="diameter = -1"):
        Units(diameter=-1)
    with pytest.raises(ValueError, match="quantity = 'pressure'"):
        Units().scale("pressure")


def test_the_three_parametrizations_agree():
    by_gamma = drive_from_gamma(3.0, 0.3, 4.45)
    assert by_gamma.gamma == pytest.approx(3.0) and by_gamma.f_star == pytest.approx(0.3)
    assert by_gamma.frequency == pytest.approx(0.3 / math.sqrt(4.45))
    assert by_gamma.a_max == pytest.approx(3.0)
    assert by_gamma.v_max == pytest.approx(2 * math.pi * by_gamma.amplitude * by_gamma.frequency)
    others = [
        drive_from_amplitude(by_gamma.amplitude, by_gamma.frequency, 4.45),
        drive_from_vmax(by_gamma.v_max, by_gamma.frequency, 4.45),
        drive_from_vmax(by_gamma.v_max, depth=4.45, a_max=by_gamma.a_max),
        drive_from_gamma(3.0, depth=4.45, frequency=by_gamma.frequency),
    ]
    for drive in others:
        for key, value in by_gamma.as_dict().items():
            assert drive.as_dict()[key] == pytest.approx(value, rel=1e-12), key


def test_drive_matches_the_scene():
    drive = drive_from_gamma(3.0, 0.27, 4.0)
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, **drive.layer_arguments())
    assert scene.amplitude == pytest.approx(drive.amplitude, rel=1e-12)
    assert scene.frequency == pytest.approx(drive.frequency, rel=1e-12)
    assert scene.period == pytest.approx(drive.period, rel=1e-12)


def test_seed_drives_in_si():
    u = Units(diameter=165e-6)
    # Chapter 6: V_max = 0.55 m/s, a_max = 60g, "A = 3σ, and f = 169 Hz".
    drive = u.drive_from_si(a_max=60 * G, v_max=0.55)
    si = u.drive_to_si(drive)
    assert si["frequency"] == pytest.approx(169, rel=0.015)
    assert drive.amplitude == pytest.approx(3.0, rel=0.05)
    assert si["v_max"] == pytest.approx(0.55) and si["a_max"] == pytest.approx(60 * G)
    # Chapter 3: a_max = 5g at f = 92 Hz, "V_max of the primary oscillation is 0.087 m/s".
    kink = u.drive_from_si(frequency=92.0, a_max=5 * G)
    assert u.drive_to_si(kink)["v_max"] == pytest.approx(0.087, rel=0.03)
    assert kink.gamma == pytest.approx(5.0)


def test_si_round_trip():
    u = Units()
    drive = u.drive_from_si(frequency=28.0, gamma=3.0, depth=5)
    si = u.drive_to_si(drive)
    assert si["frequency"] == pytest.approx(28.0) and si["gamma"] == pytest.approx(3.0)
    # f* = f·√(Nσ/g) in SI
    assert si["f_star"] == pytest.approx(28.0 * math.sqrt(5 * 165e-6 / G))
    again = u.drive_from_si(frequency=si["frequency"], amplitude=si["amplitude"], depth=5)
    assert again.as_dict() == pytest.approx(drive.as_dict(), rel=1e-12)


def test_bad_drives_are_refused():
    with pytest.raises(ValueError, match="exactly one of f_star"):
        drive_from_gamma(3.0)
    with pytest.raises(ValueError, match="needs depth"):
        drive_from_gamma(3.0, 0.3)
    with pytest.raises(ValueError, match="gamma = -1"):
        drive_from_gamma(-1.0, 0.3, 4)
    with pytest.raises(ValueError, match="exactly one of frequency"):
        drive_from_vmax(0.5, 0.2, a_max=3.0)
    with pytest.raises(ValueError, match="frequency = 0"):
        Drive(1.0, 0.0)
    with pytest.raises(ValueError, match="no depth"):
        drive_from_amplitude(1.0, 0.2).layer_arguments()
    with pytest.raises(ValueError, match="exactly one of amplitude"):
        Units().drive_from_si(frequency=30.0, amplitude=1e-4, gamma=3.0)
    with pytest.raises(ValueError, match="a_max= and v_max="):
        Units().drive_from_si(gamma=3.0)
    assert drive_from_amplitude(1.0, 0.2).f_star is None
