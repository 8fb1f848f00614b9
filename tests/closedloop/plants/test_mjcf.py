"""The generated MJCF: its robot and floor as the module documents them (the string, then the
model MuJoCo compiles from it where MuJoCo is installed)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slipbench.closedloop.plants import mjcf
from slipbench.closedloop.plants.body import Body, Terrain

BODY = Body.derive(0.5)
PATCHED = Terrain(
    friction=1.0,
    rolling_resistance=0.0,
    patches=np.array([[1.0, 3.0, -1.0, 1.0], [2.0, 4.0, 0.0, 2.0]]),
    patch_friction=np.array([0.3, 0.1]),
    patch_rolling_resistance=np.array([0.0, 0.2]),
)
EXTENT = (-5.0, 5.0, -4.0, 4.0)


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split()]


def test_the_robot_has_ellipsoid_tyres_servos_from_the_torque_and_frictionless_casters():
    root = ET.fromstring(mjcf.robot_mjcf(BODY, Terrain(), timestep=0.001))
    option = root.find("option")
    assert (option.get("timestep"), option.get("cone")) == ("0.001", "elliptic")
    for joint in mjcf.WHEEL_JOINTS:
        tyre = root.find(f".//geom[@name='{joint}_tyre']")
        assert tyre.get("type") == "ellipsoid"  # one contact: a cylinder's two rims scrub
        r = BODY.wheel_radius
        assert_allclose(_floats(tyre.get("size")), [r, mjcf.TYRE_HALF_WIDTH_PER_RADIUS * r, r])
    kv = BODY.wheel_torque * BODY.wheel_radius / mjcf.SERVO_SATURATION_SPEED
    assert_allclose(kv, 29.7243, rtol=1e-5)  # the prototype's 30 N m s/rad at b = 0.5 m
    for act, joint in zip(mjcf.ACTUATORS, mjcf.WHEEL_JOINTS, strict=True):
        servo = root.find(f".//velocity[@name='{act}']")
        assert servo.get("joint") == joint
        assert_allclose(float(servo.get("kv")), kv, rtol=1e-11)
        assert_allclose(_floats(servo.get("forcerange")), [-BODY.wheel_torque, BODY.wheel_torque])
    casters = root.findall(".//geom[@condim='1']")
    assert sorted(c.get("name") for c in casters) == ["caster_front", "caster_rear"]
    assert all(c.get("priority") == "2" for c in casters)  # their frictionless condim holds
    assert_allclose(
        sorted(_floats(c.get("pos"))[0] for c in casters),
        [-BODY.caster_offset, BODY.caster_offset],
    )


@pytest.mark.parametrize("timestep", [0.001, 0.002])
def test_the_floor_holds_its_own_friction_and_a_solref_fit_for_the_step(timestep):
    floor = ET.fromstring(mjcf.robot_mjcf(BODY, Terrain(friction=0.3), timestep=timestep)).find(
        ".//geom[@name='floor']"
    )
    assert floor.get("priority") == "1"  # else MuJoCo takes the larger of the two frictions
    assert _floats(floor.get("friction"))[0] == 0.3
    assert floor.get("condim") == "3"
    assert_allclose(_floats(floor.get("solref")), [2 * timestep, 1.0], rtol=1e-12)
    assert _floats(floor.get("solimp")) == list(mjcf.SOLIMP)


def test_rolling_resistance_is_not_in_the_floor_whose_contacts_have_condim_3():
    """MuJoCo's rolling friction (condim 6) lifts a rolling tyre: the loop applies c_rr as a
    wheel torque instead (test_mujoco.py), and a patch of another c_rr alone leaves the floor
    one plane."""
    sand = Terrain(
        friction=0.8,
        rolling_resistance=0.2,
        patches=np.array([[1.0, 2.0, -1.0, 1.0]]),
        patch_friction=np.array([0.8]),
        patch_rolling_resistance=np.array([0.0]),
    )
    root = ET.fromstring(mjcf.robot_mjcf(BODY, sand))
    floor = root.find(".//geom[@name='floor']")
    assert floor.get("condim") == "3"
    assert _floats(floor.get("friction")) == [0.8, 0.005, 0.0001]
    assert len(root.findall(".//geom[@priority='1']")) == 1


def test_patches_tile_the_extent_with_the_terrains_values_and_no_overlap():
    cells = np.array(mjcf.floor_cells(PATCHED, EXTENT))
    x_lo, x_hi, y_lo, y_hi = EXTENT
    area = ((cells[:, 1] - cells[:, 0]) * (cells[:, 3] - cells[:, 2])).sum()
    assert_allclose(area, (x_hi - x_lo) * (y_hi - y_lo), rtol=1e-12)  # covered, no overlap
    assert (cells[:, 0] >= x_lo).all()
    assert (cells[:, 1] <= x_hi).all()
    # every cell's values are the terrain's at any point inside it (the last patch wins)
    rng = np.random.default_rng(0)
    for x0, x1, y0, y1, mu in cells:
        xs, ys = rng.uniform(x0, x1, 20), rng.uniform(y0, y1, 20)
        assert (PATCHED.at(xs, ys)[0] == mu).all()
    assert sorted(set(cells[:, 4])) == [0.1, 0.3, 1.0]


def test_a_patched_floor_is_boxes_whose_top_is_the_ground_plane():
    root = ET.fromstring(mjcf.robot_mjcf(BODY, PATCHED, extent=EXTENT))
    assert root.find(".//geom[@name='floor']") is None
    tiles = root.findall(".//geom[@type='box'][@priority='1']")
    assert len(tiles) == len(mjcf.floor_cells(PATCHED, EXTENT))
    for tile in tiles:
        z, half = _floats(tile.get("pos"))[2], _floats(tile.get("size"))[2]
        assert_allclose(z + half, 0.0, atol=1e-15)
    assert {t.get("condim") for t in tiles} == {"3"}


def test_a_patched_floor_needs_its_extent():
    with pytest.raises(ValueError, match="needs the floor's extent"):
        mjcf.robot_mjcf(BODY, PATCHED)


def test_mujoco_compiles_it_with_the_bodys_mass_and_the_floors_friction_in_the_contact():
    mujoco = pytest.importorskip("mujoco")
    for terrain, extent in ((Terrain(friction=0.4), None), (PATCHED, EXTENT)):
        model = mujoco.MjModel.from_xml_string(mjcf.robot_mjcf(BODY, terrain, extent=extent))
        assert_allclose(model.body_mass.sum(), BODY.mass, rtol=1e-12)
        data = mujoco.MjData(model)
        for _ in range(200):  # settled on its tyres (it starts touching the floor)
            mujoco.mj_step(model, data)
        tyres = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{j}_tyre") for j in
                 mjcf.WHEEL_JOINTS}  # fmt: skip
        touching = [c for c in data.contact[: data.ncon] if {c.geom1, c.geom2} & tyres]
        assert len(touching) == 2  # one contact per tyre
        # the robot stands at the origin: mu 0.4 there, 1.0 outside the patches too
        expected = 0.4 if extent is None else 1.0
        assert [c.friction[0] for c in touching] == [expected, expected]
