"""The physical robot's derived defaults and the terrain lookup."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from slipbench.closedloop.plants.body import GRAVITY, Body, Physics, Terrain


def test_derived_defaults_are_the_prototypes_numbers_at_half_a_metre():
    body = Body.derive(0.5)
    assert_allclose(
        [body.wheel_radius, body.mass, body.caster_offset], [0.10, 20.2, 0.25], rtol=1e-12
    )
    # 0.3 m g r: 0.3 * 20.2 kg * 9.81 m/s^2 * 0.1 m = 5.945 N m (the prototype's 6 N m)
    assert_allclose(body.wheel_torque, 5.94486, rtol=1e-5)
    assert_allclose(body.weight_per_wheel, 20.2 * GRAVITY / 2, rtol=1e-12)


def test_given_numbers_win_over_the_derived_ones():
    body = Body.derive(0.5, wheel_radius=0.2, mass=10.0, wheel_torque=3.0, caster_offset=0.1)
    assert (body.wheel_radius, body.mass, body.wheel_torque, body.caster_offset) == (
        0.2,
        10.0,
        3.0,
        0.1,
    )
    # the torque's default follows the given mass and radius
    assert_allclose(
        Body.derive(0.5, wheel_radius=0.2, mass=10.0).wheel_torque, 0.3 * 10 * GRAVITY * 0.2
    )


def test_terrain_patches_hold_on_their_rectangle_and_the_last_listed_wins():
    terrain = Terrain(
        friction=1.0,
        rolling_resistance=0.01,
        patches=np.array([[0.0, 2.0, 0.0, 2.0], [1.0, 3.0, 1.0, 3.0]]),
        patch_friction=np.array([0.3, 0.1]),
        patch_rolling_resistance=np.array([0.0, 0.2]),
    )
    x = np.array([-1.0, 0.5, 1.5, 2.0, 2.5, 3.5])
    y = np.array([-1.0, 0.5, 1.5, 2.0, 2.5, 0.5])
    mu, crr = terrain.at(x, y)
    assert_array_equal(mu, [1.0, 0.3, 0.1, 0.1, 0.1, 1.0])
    assert_array_equal(crr, [0.01, 0.0, 0.2, 0.2, 0.2, 0.01])
    assert terrain.lowest_friction == 0.1


def test_a_physics_of_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="traction' or 'mujoco"):
        Physics("kinematic", Body.derive(0.5))
