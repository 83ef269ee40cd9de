"""``handeye plan --urdf``: an arm read from its URDF (the ``urdf`` extra), its forward model
against yourdfpy's own, its inverse kinematics as the planner's reachability filter."""

from __future__ import annotations

import builtins
import json

import numpy as np
import pytest

import handeye
from handeye.cli import main

yourdfpy = pytest.importorskip(
    "yourdfpy", reason="the optional extra 'urdf' (yourdfpy) is not installed"
)

from handeye.sim.arms import inverse  # noqa: E402
from handeye.sim.urdf import load_urdf, reachable  # noqa: E402

#: A UR5e as its URDF writes it (ur_description's joint origins), a fixed joint to tool0, and a
#: camera link off the last moving one. Two joints with axes off z, to test the axis handling.
UR5E = """<?xml version="1.0"?>
<robot name="ur5e">
  <link name="world"/><link name="base_link"/><link name="shoulder_link"/>
  <link name="upper_arm_link"/><link name="forearm_link"/><link name="wrist_1_link"/>
  <link name="wrist_2_link"/><link name="wrist_3_link"/><link name="flange"/><link name="tool0"/>
  <link name="slider"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/>
    <origin xyz="0.1 0 0.02" rpy="0 0 0.3"/></joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283" upper="6.283" effort="150" velocity="3.14"/></joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283" upper="6.283" effort="150" velocity="3.14"/></joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="150" velocity="3.14"/></joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283" upper="6.283" effort="28" velocity="6.28"/></joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283" upper="6.283" effort="28" velocity="6.28"/></joint>
  <joint name="wrist_3_joint" type="continuous">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="1.570796327 3.141592654 3.141592654"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="flange_joint" type="fixed"><parent link="wrist_3_link"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.570796327 -1.570796327"/></joint>
  <joint name="tool0_joint" type="fixed"><parent link="flange"/><child link="tool0"/>
    <origin xyz="0 0 0.01" rpy="1.570796327 0 1.570796327"/></joint>
  <joint name="slider_joint" type="prismatic"><parent link="tool0"/><child link="slider"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="1" velocity="1"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "ur5e.urdf"
    path.write_text(UR5E)
    return path


def yourdfpy_forward(path, names, q, base, tip):
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)
    out = []
    for row in q:
        robot.update_cfg(dict(zip(names, row, strict=True)))
        out.append(robot.get_transform(frame_to=tip, frame_from=base))
    return np.array(out)


def test_the_forward_model_is_yourdfpys(urdf):
    arm = load_urdf(urdf, "tool0")
    assert arm.joint_names[0] == "shoulder_pan_joint" and arm.dof == 6
    assert arm.q_min[5] == pytest.approx(-np.pi)  # continuous
    q = np.random.default_rng(0).uniform(-3.0, 3.0, (8, 6))
    expected = yourdfpy_forward(urdf, arm.joint_names, q, "world", "tool0")
    np.testing.assert_allclose(arm.forward(q), expected, atol=1e-9)
    sub = load_urdf(urdf, "wrist_3_link", base="base_link")
    expected = yourdfpy_forward(urdf, sub.joint_names, q, "base_link", "wrist_3_link")
    np.testing.assert_allclose(sub.forward(q), expected, atol=1e-9)


def test_the_chain_is_the_urdf_arm(urdf):
    arm = load_urdf(urdf, "tool0")
    chain = arm.chain()
    assert chain.joint_names == arm.joint_names and chain.dof == 6
    q = np.random.default_rng(2).uniform(-3.0, 3.0, (10, 6))
    np.testing.assert_allclose(chain.forward(q), arm.forward(q), rtol=0, atol=1e-12)


def test_the_jacobian_is_the_derivative_of_the_forward_model(urdf):
    from handeye.geometry import rotvec_from_matrix

    arm = load_urdf(urdf, "tool0")
    q = np.random.default_rng(1).uniform(-2.0, 2.0, 6)
    J, T = arm.jacobian(q)
    h = 1e-6
    for i in range(6):
        Tp = arm.forward(q + h * np.eye(6)[i])
        w = rotvec_from_matrix(Tp[:3, :3] @ T[:3, :3].T) / h
        v = (Tp[:3, 3] - T[:3, 3]) / h
        np.testing.assert_allclose(J[:, i], np.r_[w, v], atol=1e-5)


def test_the_inverse_kinematics_reaches_what_the_arm_can(urdf):
    arm = load_urdf(urdf, "tool0")
    q = np.random.default_rng(2).uniform(-2.5, 2.5, (20, 6))
    G = arm.forward(q)
    q_ik, ok = inverse(arm, G, rng=0)
    assert ok.mean() >= 0.9
    np.testing.assert_allclose(arm.forward(q_ik[ok]), G[ok], atol=1e-7)
    far = G.copy()
    far[:, :3, 3] += [3.0, 0.0, 0.0]  # beyond the 0.85 m reach
    assert not reachable(arm)(far).any()


def test_plan_keeps_the_poses_the_urdf_arm_reaches(urdf, tmp_path, capsys):
    out = tmp_path / "next.csv"
    argv = ["plan", "--urdf", urdf, "--tip", "tool0", "--fixed-at", "0.45,0.1,0.0",
            "--poses", "6", "--candidates", "300", "-o", out, "--json"]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_feasible"] < result["n_candidates"]  # the arm reaches only some views
    G = handeye.io.read_poses(out).poses
    assert len(G) == 6 and reachable(load_urdf(urdf, "tool0"))(G).all()


def test_errors_at_the_door(urdf, tmp_path, monkeypatch, capsys):
    with pytest.raises(handeye.InputError, match="no link 'flange2'"):
        load_urdf(urdf, "flange2")
    with pytest.raises(handeye.InputError, match="is not below 'tool0'"):
        load_urdf(urdf, "base_link", base="tool0")
    with pytest.raises(handeye.InputError, match="joint 'slider_joint' is prismatic"):
        load_urdf(urdf, "slider")
    with pytest.raises(handeye.InputError, match="no revolute joint"):
        load_urdf(urdf, "base_link")
    with pytest.raises(handeye.InputError, match=r"missing\.urdf: no such file"):
        load_urdf(tmp_path / "missing.urdf", "tool0")
    (tmp_path / "bad.urdf").write_text("<robot")
    with pytest.raises(handeye.InputError, match=r"bad\.urdf: not a readable URDF"):
        load_urdf(tmp_path / "bad.urdf", "tool0")
    assert main(["plan", "--urdf", str(urdf)]) == 2
    assert "--urdf needs --tip LINK" in capsys.readouterr().err
    assert main(["plan", "--tip", "tool0"]) == 2
    assert "--tip and --base go with --urdf FILE" in capsys.readouterr().err
    real_import = builtins.__import__

    def no_yourdfpy(name, *args, **kwargs):
        if name == "yourdfpy":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_yourdfpy)
    with pytest.raises(handeye.InputError, match=r"optional extra 'urdf' \(yourdfpy\)"):
        load_urdf(urdf, "tool0")
