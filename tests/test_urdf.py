"""``mecanum-twin robot URDF`` (mecanum_twin/robot/urdf.py): a URDF written here in the layout ROS 2 Mecanum
descriptions use (base_footprint -> base_link, four continuous wheel joints, no rollers, meshes by
``package://`` paths that do not exist, right-hand joints mirrored), read into [params] and a topic-map
skeleton, checked against the values written; and the refusals."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from mecanum_twin.model.params import Params
from mecanum_twin.robot import URDFError, read_urdf
from mecanum_twin.sim.scenario import parse_params

from mecanum_twin.robot.example import BASE, CORNERS, L1, L2, LIDAR, WHEEL, description


@pytest.fixture
def urdf(tmp_path):
    p = tmp_path / "robot.urdf"
    p.write_text(description())
    return p


def test_a_ros2_mecanum_description_reads(urdf):
    d = read_urdf(urdf)
    # eq. (4)'s rows: 1 front left, 2 front right, 3 rear right, 4 rear left; mirrored right-hand joints -1
    assert [w.joint for w in d.wheels] == ["front_left_wheel_joint", "front_right_wheel_joint",
                                           "rear_right_wheel_joint", "rear_left_wheel_joint"]
    assert [w.sign for w in d.wheels] == [1, -1, -1, 1]
    np.testing.assert_allclose([w.position[:2] for w in d.wheels], [(L1, L2), (L1, -L2), (-L1, -L2), (-L1, L2)],
                               rtol=0, atol=1e-15)
    p = d.params
    assert p["r"] == WHEEL["r"] and "collision cylinder" in d.read["r"]
    assert p["l_1"] == pytest.approx(L1, abs=1e-15) and p["l_2"] == pytest.approx(L2, abs=1e-15)
    # chassis: base_link and the laser (base_footprint and the IMU carry no inertial), about the wheels' centre z
    b, lid = BASE, LIDAR
    assert p["m_1"] == pytest.approx(b["m"] + lid["m"], rel=1e-15)
    J_1 = b["izz"] + b["m"] * (b["com"][0] ** 2 + b["com"][1] ** 2) + lid["izz"] + lid["m"] * lid["xyz"][0] ** 2
    assert p["J_1"] == pytest.approx(J_1, rel=1e-14)
    # a wheel: its own inertia about its axle (the link's y axis, mirrored or not) and about the vertical
    assert p["m_2"] == WHEEL["m"]
    assert p["J_2"] == pytest.approx(WHEEL["iyy"], rel=1e-12)
    assert p["J_3"] == pytest.approx(WHEEL["ixx"], rel=1e-12)
    assert not d.defaults and not d.notes
    assert d.base == "base_link" and "laser_link" in d.chassis_links


def test_the_params_table_is_a_scenario_table(urdf, tmp_path):
    from mecanum_twin.robot import write_robot

    out = tmp_path / "robot.toml"
    write_robot(read_urdf(urdf), out)
    table = tomllib.loads(out.read_text())["params"]
    params = parse_params(str(out), "params", table, Params())
    assert params.r == WHEEL["r"] and params.l_1 == pytest.approx(L1) and params.m_1 == pytest.approx(12.2)
    assert params.k_a == Params().k_a            # not in a URDF: Table 1's
    assert "not in a URDF: r_e, R_a, k_a" in out.read_text()
    from mecanum_twin.sim.scenario import read_params_file

    write_robot(read_urdf(urdf), tmp_path / "plant.toml", table="plant_params")   # a --params file
    assert read_params_file(tmp_path / "plant.toml")[1] == params


def test_values_it_cannot_read_are_named_with_the_default(tmp_path):
    p = tmp_path / "bare.urdf"
    p.write_text(description(base_inertial=False, collision=False, inertial=False))
    d = read_urdf(p)
    default = Params()
    assert d.params["r"] == default.r and "no wheel link has a collision cylinder" in d.defaults["r"]
    assert d.params["m_2"] == default.m_2 and "J_2" in d.defaults and "J_2" not in d.params
    # the laser still has a mass: the chassis is read from it alone
    assert d.params["m_1"] == LIDAR["m"] and d.read["m_1"].startswith("the inertials of")


def test_radius_from_the_inertial_when_no_collision_shape(tmp_path):
    p = tmp_path / "r.urdf"
    p.write_text(description(collision=False))
    d = read_urdf(p)
    assert d.params["r"] == pytest.approx(math.sqrt(2 * WHEEL["iyy"] / WHEEL["m"]), rel=1e-12)
    assert "uniform disc" in d.read["r"]


def test_rollers_are_not_wheels(tmp_path):
    p = tmp_path / "rollers.urdf"
    p.write_text(description(rollers=6))
    d = read_urdf(p)
    assert [w.joint for w in d.wheels][0] == "front_left_wheel_joint"
    assert d.params["m_2"] == pytest.approx(WHEEL["m"] + 6 * 0.01, rel=1e-14)
    # the rollers at 0.04 m from the axle add m d^2 about it
    assert d.params["J_2"] == pytest.approx(WHEEL["iyy"] + 6 * (0.01 * 0.04 ** 2 + 1e-6), rel=1e-9)


@pytest.mark.parametrize("corners, needle", [
    ({k: v for k, v in list(CORNERS.items())[:3]}, "not a four-wheel base: 3 wheel joints"),
    (CORNERS | {"spare_wheel_joint": ((0.0, 0.1), "0 1 0", "0 0 0")}, "not a four-wheel base: 5 wheel joints"),
    ({k: ((x, y), "1 0 0", rpy) for k, ((x, y), _, rpy) in CORNERS.items()}, "allowed: along base_link's y axis"),
    ({k: ((x, abs(y)), ax, rpy) for k, ((x, y), ax, rpy) in CORNERS.items()}, "allowed: one wheel at each corner"),
])
def test_not_a_four_wheel_base_is_refused(tmp_path, corners, needle):
    p = tmp_path / "bad.urdf"
    p.write_text(description(corners))
    with pytest.raises(URDFError) as err:
        read_urdf(p)
    assert needle in str(err.value) and "\n" not in str(err.value) and str(p) in str(err.value)


def test_not_a_urdf_is_refused(tmp_path):
    for name, text, needle in [("m.xml", "<mujoco/>", "the root element is <mujoco>"),
                               ("j.urdf", "{not xml", "not XML"),
                               ("b.urdf", '<robot name="x"><joint name="j" type="fixed"/></robot>', "MuJoCo")]:
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(URDFError, match=needle) as err:
            read_urdf(p)
        assert "\n" not in str(err.value)
    with pytest.raises(URDFError, match="file not found"):
        read_urdf(tmp_path / "none.urdf")


def test_robot_command(urdf, tmp_path, capsys):
    from mecanum_twin.cli.main import main
    from mecanum_twin.logs.bag import read_topic_map

    out = tmp_path / "robot.toml"
    assert main(["robot", str(urdf), "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "front_right_wheel_joint" in stdout and str(out) in stdout
    topics = tmp_path / "robot_topics.toml"
    m = read_topic_map(topics)
    assert m["joints"]["wheels"] == {"front_left_wheel_joint": 1, "front_right_wheel_joint": 2,
                                     "rear_right_wheel_joint": 3, "rear_left_wheel_joint": 4}
    assert m["joints"]["signs"] == {"front_right_wheel_joint": -1, "rear_right_wheel_joint": -1}
    bad = tmp_path / "three.urdf"
    bad.write_text(description({k: v for k, v in list(CORNERS.items())[:3]}))
    assert main(["robot", str(bad), "--out", str(tmp_path / "never.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "3 wheel joints" in err[0] and not (tmp_path / "never.toml").exists()


def test_a_base_link_off_the_wheels_centre_is_named(tmp_path):
    """A base_link at the rear axle: l_1, l_2 are measured from the wheels' centre, and a note says how far."""
    p = tmp_path / "rear.urdf"
    p.write_text(description({k: ((x + L1, y), ax, rpy) for k, ((x, y), ax, rpy) in CORNERS.items()}))
    d = read_urdf(p)
    assert d.params["l_1"] == pytest.approx(L1, abs=1e-15) and d.params["l_2"] == pytest.approx(L2, abs=1e-15)
    assert any("off the wheels' centre" in n and str(L1) in n for n in d.notes), d.notes
