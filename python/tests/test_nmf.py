"""The Python package against the command line on the same inputs, and its errors.

A tiny model is trained once with the `nmf` binary (`NMF_BIN`, default the workspace's
`target/debug/nmf`, which `cargo test` builds)."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import nmf

ROOT = pathlib.Path(__file__).resolve().parents[2]
TINY = """[grasps]
samples = 200
anchors = 4
[collision_labels]
per_trajectory = 8
[model]
points = 64
k = 8
edge_channels = [8, 8]
feature = 16
layers = 3
hidden = 16
[train]
clouds_per_step = 1
poses_per_cloud = 64
samples_per_epoch = 256
validation_fraction = 0.25
"""


def numbers(v):
    """A vector as the CLI's comma-separated list, every digit kept."""
    return ",".join(repr(float(x)) for x in v)


def cli(*args):
    binary = os.environ.get("NMF_BIN", str(ROOT / "target" / "debug" / "nmf"))
    out = subprocess.run([binary, "--json", *args], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="session")
def model_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    config = d / "tiny.toml"
    config.write_text(TINY)
    cli("--config", str(config), "generate", "box_a", "--trajectories", "16", "--out", str(d / "data"))
    cli("--config", str(config), "train", "--data", str(d / "data"), "--out", str(d / "model"), "--epochs", "1")
    return d / "model"


def test_fk_and_jacobian_match_the_cli():
    robot = nmf.Robot.panda()
    assert robot.dof == 7 and len(robot.joint_names) == 7
    q = robot.home + 0.1
    doc = cli("robot", "fk", "--q", numbers(q))
    np.testing.assert_array_equal(robot.fk(q), np.array(doc["tcp"]["matrix"]))
    # The Jacobian's linear rows are the TCP's velocity: a finite difference agrees.
    j = robot.jacobian(q)
    assert j.shape == (6, 7)
    h = 1e-6
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = h
        v = (robot.fk(q + dq)[:3, 3] - robot.fk(q - dq)[:3, 3]) / (2 * h)
        np.testing.assert_allclose(j[:3, k], v, atol=1e-6)


PLANAR = """<robot name="planar"><link name="a"/><link name="b"/>
<joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/>
<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>"""


def test_a_urdf_robot_matches_the_cli(tmp_path):
    path = tmp_path / "planar.urdf"
    path.write_text(PLANAR)
    robot = nmf.Robot.from_urdf(path)
    assert robot.dof == 1 and robot.name == "planar"
    np.testing.assert_array_equal(robot.lower, [-1.0])
    np.testing.assert_array_equal(robot.velocity_limits, [1.0])
    doc = cli("robot", "fk", "--urdf", str(path), "--q", "0.5")
    np.testing.assert_array_equal(robot.fk([0.5]), np.array(doc["tcp"]["matrix"]))
    # The Franka hand mounted on the tip: the TCP moves along the hand's z, as in the CLI.
    hand = nmf.Robot.from_urdf(path, gripper_mount=np.eye(4))
    assert hand.fk([0.0])[2, 3] > 0.1
    # The controller needs a URDF robot's acceleration limits.
    with pytest.raises(ValueError, match="acceleration_limits"):
        nmf.Controller("oracle", robot, object="box_a")


def test_ik_matches_the_cli():
    robot = nmf.Robot.panda()
    target = [0.5, 0.1, 0.3, 0.0, 1.0, 0.0, 0.0]
    doc = cli("robot", "ik", "--pose", numbers(target), "--seed", "0")
    r = robot.ik(np.array(target), seed=0)
    assert r["success"] and doc["success"]
    np.testing.assert_array_equal(r["q"], np.array(doc["q"]))
    # A (4, 4) target is the same pose.
    r4 = robot.ik(robot.fk(r["q"]), seed=0)
    assert r4["success"] and r4["position_error"] < 1e-3


def test_query_matches_the_cli(model_dir):
    model = nmf.Model.load(model_dir)
    assert model.object == ("box_a", 1.0)
    poses = np.array([[0.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0], [0.3, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0], [1e3, 0, 0, 1, 0, 0, 0]])
    args = ["query", "--model", str(model_dir)]
    for p in poses:
        args.append("--pose=" + numbers(p))
    doc = cli(*args)["predictions"]
    got = model.query(poses)
    assert got["path_length"].shape == (3,)
    # The CLI prints float32 answers as JSON numbers; they are the same values.
    np.testing.assert_array_equal(got["path_length"].astype(np.float32), np.array([d["path_length"] for d in doc], dtype=np.float32))
    np.testing.assert_array_equal(got["collision"].astype(np.float32), np.array([d["collision_probability"] for d in doc], dtype=np.float32))
    inside = list(got["in_training_region"])
    assert inside == [d["in_training_region"] for d in doc]
    # Just above the object, where the trajectories end: inside; a kilometre away: not.
    assert inside[0] and not inside[2]
    # (N, 4, 4) matrices are the same poses; an embedded object answers the same.
    matrices = np.array([_matrix(p) for p in poses])
    embedded = model.embed()
    np.testing.assert_allclose(embedded.query(matrices)["path_length"], got["path_length"], rtol=1e-5, atol=1e-6)


def _matrix(p):
    x, y, z, w, i, j, k = p
    r = np.array(
        [
            [1 - 2 * (j * j + k * k), 2 * (i * j - k * w), 2 * (i * k + j * w)],
            [2 * (i * j + k * w), 1 - 2 * (i * i + k * k), 2 * (j * k - i * w)],
            [2 * (i * k - j * w), 2 * (j * k + i * w), 1 - 2 * (i * i + j * j)],
        ]
    )
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = [x, y, z]
    return m


def test_controller_drives_the_hand_to_a_moving_grasp():
    """The oracle controller in a closed loop on an integrated arm: the reach error falls."""
    robot = nmf.Robot.panda()
    ctrl = nmf.Controller("oracle", robot, object="box_a", seed=1)
    assert ctrl.dt == pytest.approx(0.02)
    object_pose = ctrl.rest.copy()
    object_pose[:3, 3] += [0.5, 0.0, 0.0]
    velocity = np.array([0.0, 0.01, 0.0])
    # Start 15 cm above the closest grasp.
    grasp = ctrl.grasp_error(robot.home, object_pose)
    start = robot.fk(robot.home)
    start[:3, 3] = object_pose[:3, 3] + [0.0, 0.0, 0.25]
    q = robot.ik(start)["q"]
    qd = np.zeros(7)
    first = ctrl.grasp_error(q, object_pose)
    for _ in range(150):
        c = ctrl.step(q, qd, object_pose, velocity)
        assert c["q"].shape == (7,) and c["path_length"] is None and c["seconds"] > 0
        q, qd = c["q"], c["qd"]
        object_pose[:3, 3] += velocity * ctrl.dt
    last = ctrl.grasp_error(q, object_pose)
    assert grasp["translation_error"] > 0
    assert last["translation_error"] < 0.5 * first["translation_error"], (first, last)


def test_learned_controller_reports_the_fields(model_dir):
    model = nmf.Model.load(model_dir)
    ctrl = nmf.Controller(model, config={"mpc": {"particles": 32}}, seed=3)
    robot = nmf.Robot.panda()
    pose = ctrl.rest.copy()
    pose[:3, 3] += [0.5, 0.0, 0.0]
    c = ctrl.step(robot.home, np.zeros(7), pose)
    assert c["path_length"] >= 0.0 and 0.0 <= c["collision"] <= 1.0
    # The same seed and inputs give the same command.
    again = nmf.Controller(model, config={"mpc": {"particles": 32}}, seed=3).step(robot.home, np.zeros(7), pose)
    np.testing.assert_array_equal(c["q"], again["q"])


def test_bad_input_raises(tmp_path):
    robot = nmf.Robot.panda()
    with pytest.raises(ValueError, match="q: shape"):
        robot.fk(np.zeros(6))
    with pytest.raises(ValueError, match="not finite"):
        robot.fk([np.nan] * 7)
    with pytest.raises(ValueError, match="not a rotation"):
        robot.ik(np.ones((4, 4)))
    with pytest.raises(nmf.Error, match="no-such-model"):
        nmf.Model.load(tmp_path / "no-such-model")
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="x"><link')
    with pytest.raises(nmf.Error, match="broken.urdf: malformed URDF"):
        nmf.Robot.from_urdf(broken)
    with pytest.raises(nmf.Error, match="particles"):
        nmf.Controller("oracle", object="box_a", config={"mpc": {"particles": 0}})
    with pytest.raises(nmf.Error, match="unknown field"):
        nmf.Controller("oracle", object="box_a", config={"mpc": {"particle": 8}})
    with pytest.raises(ValueError, match="oracle needs"):
        nmf.Controller("oracle")
    with pytest.raises(nmf.Error, match="no_such_object"):
        nmf.Controller("oracle", object="no_such_object")
    with pytest.raises(nmf.Error, match="exclude each other"):
        nmf.eval_grasp(tmp_path / "g", objects=["box_a"], oracle=True, no_oracle=True)
    assert not (tmp_path / "g").exists()


def test_a_third_party_urdf_with_mesh_collisions():
    """pybullet's KUKA iiwa (STL collision meshes): loads with a collision model, and its
    FK is pybullet's own."""
    p = pytest.importorskip("pybullet")
    pybullet_data = pytest.importorskip("pybullet_data")
    urdf = pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf"
    robot = nmf.Robot.from_urdf(urdf)
    assert robot.dof == 7
    assert not any("mesh" in w for w in robot.warnings), robot.warnings
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(urdf, useFixedBase=True, physicsClientId=client)
        n = p.getNumJoints(body, physicsClientId=client)
        movable = [j for j in range(n) if p.getJointInfo(body, j, physicsClientId=client)[2] != p.JOINT_FIXED]
        rng = np.random.default_rng(0)
        for _ in range(20):
            q = rng.uniform(robot.lower, robot.upper)
            for j, v in zip(movable, q):
                p.resetJointState(body, j, v, physicsClientId=client)
            s = p.getLinkState(body, n - 1, computeForwardKinematics=True, physicsClientId=client)
            m = robot.fk(q)
            np.testing.assert_allclose(m[:3, 3], s[4], atol=1e-5)
            rot = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
            np.testing.assert_allclose(m[:3, :3], rot, atol=1e-5)
    finally:
        p.disconnect(client)
    # The oracle controller drives it (acceleration limits from the config).
    ctrl = nmf.Controller("oracle", robot, object="box_a", config={"robot": {"acceleration_limits": [10.0] * 7}, "mpc": {"particles": 32}})
    pose = ctrl.rest.copy()
    pose[:3, 3] += [0.5, 0.0, 0.0]
    c = ctrl.step(robot.home, np.zeros(7), pose)
    assert np.all(np.isfinite(c["q"]))


def _tiny_dict():
    """TINY as the dict of tables the stages take."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        return None
    return tomllib.loads(TINY)


def test_stages_write_what_the_cli_writes(model_dir, tmp_path):
    """The same stage with the same configuration, once from Python and once from the
    binary, gives the same files, byte for byte."""
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    as_dict = _tiny_dict()
    given = as_dict if as_dict is not None else str(config)
    r = nmf.grasps("box_a", tmp_path / "py.json", config=given)
    cli("--config", str(config), "grasps", "box_a", "--out", str(tmp_path / "cli.json"))
    assert (tmp_path / "py.json").read_bytes() == (tmp_path / "cli.json").read_bytes()
    assert r["object"] == "box_a" and r["goals"] == 2 * r["anchors"] > 0
    # The fixture's dataset was made by the binary with the same configuration.
    g = nmf.generate("box_a", tmp_path / "data", config=str(config), trajectories=16)
    ours = json.loads((tmp_path / "data" / "manifest.json").read_text())
    theirs = json.loads((model_dir.parent / "data" / "manifest.json").read_text())
    assert ours["files"] == theirs["files"] and ours["counts"] == theirs["counts"]
    assert g["counts"]["accepted"] == theirs["counts"]["accepted"]
    # Reaching with the oracle: the summary the binary writes.
    steps = ["--episodes", "1", "--steps", "20", "--object", "box_a", "--oracle"]
    cli("--config", str(config), "eval", "reach", *steps, "--out", str(tmp_path / "r-cli"))
    r = nmf.eval_reach(tmp_path / "r-py", object="box_a", oracle=True, episodes=1, steps=20, config=str(config))
    summary = json.loads((tmp_path / "r-cli" / "summary.json").read_text())["summary"]
    assert r["summary"] == summary


def test_stages_check_their_configuration(tmp_path):
    with pytest.raises(nmf.Error, match="sdf.resolution"):
        nmf.check_config({"sdf": {"resolution": 0.0}})
    with pytest.raises(nmf.Error, match="resolutoin"):
        nmf.grasps("box_a", tmp_path / "g.json", config={"sdf": {"resolutoin": 0.1}})
    with pytest.raises(nmf.Error, match="densify.waypoint_spacing"):
        nmf.generate("box_a", tmp_path / "d", config={"densify": {"waypoint_spacing": 0.0}})
    with pytest.raises(nmf.Error, match="missing"):
        nmf.train(tmp_path / "missing", tmp_path / "m")
    with pytest.raises(nmf.Error, match="grasps.anchors"):
        nmf.demo(tmp_path / "demo", config={"grasps": {"anchors": 0}})
    assert not (tmp_path / "demo").exists()
    with pytest.raises(ValueError, match="mode"):
        nmf.eval_reach(tmp_path / "r", object="box_a", oracle=True, mode="sideways")
    assert not (tmp_path / "g.json").exists() and not (tmp_path / "d").exists()
    defaults = nmf.check_config()
    assert defaults["mpc"]["particles"] == 500 and defaults["seed"] == 0
