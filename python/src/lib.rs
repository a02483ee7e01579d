//! The native part of the `nmf` Python package (`nmf._nmf`): the learned fields
//! ([`Model`], [`Embedded`]), the robot's kinematics ([`Robot`]), the grasp controller
//! ([`Controller`]) as a robot loop calls it, and the pipeline's stages (`grasps`,
//! `generate`, `train`, `eval_reach`, `eval_grasp`, `costmap`) with the CLI's
//! configuration. Arrays go in and out as numpy float64
//! arrays; poses are `(4, 4)` homogeneous matrices or `(7,)` vectors
//! `[x, y, z, qw, qx, qy, qz]`, one or a stack of them. Every library error becomes an
//! `nmf.Error` with the message the command line prints; bad arrays raise `ValueError`.

use std::path::PathBuf;

use nalgebra::Vector3;
use nmf_core::{Gripper, Object, Pose};
use nmf_mpc::{CostConfig, Mppi, MppiConfig, State};
use numpy::ndarray::{Array1, Array2, ArrayD};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods};
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::Deserialize;

pyo3::create_exception!(
    _nmf,
    Error,
    PyException,
    "An nmf error: a bad file, configuration or parameter (the message names it)."
);

/// A library error as Python sees it: its message and its causes, as the CLI prints them.
fn error(e: impl std::error::Error + 'static) -> PyErr {
    Error::new_err(nmf_core::explain(&e))
}

fn invalid(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// Any array-like as a float64 array (numpy converts lists and other dtypes).
fn array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<ArrayD<f64>> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj, "float64"))?;
    let a = a
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| invalid(format!("{what}: not an array of numbers")))?;
    Ok(a.readonly().as_array().to_owned())
}

/// A vector of `n` finite numbers (`n` = 0: any length).
fn vector(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<f64>> {
    let a = array(obj, what)?;
    if a.ndim() != 1 || (n > 0 && a.len() != n) {
        let want = if n > 0 {
            format!("({n},)")
        } else {
            "a vector".into()
        };
        return Err(invalid(format!(
            "{what}: shape {:?}, expected {want}",
            a.shape()
        )));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(invalid(format!("{what}: not finite")));
    }
    Ok(a.iter().copied().collect())
}

/// One pose from a `(4, 4)` matrix or a `(7,)` vector.
fn pose_of(v: &[f64], shape: &[usize], what: &str) -> PyResult<Pose> {
    let parsed = match shape {
        [4, 4] => nmf_core::se3::pose_from_matrix(&std::array::from_fn(|r| {
            std::array::from_fn(|c| v[r * 4 + c])
        })),
        [7] => nmf_core::se3::pose_from_parts([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]]),
        _ => unreachable!("shapes are checked by the callers"),
    };
    parsed.map_err(|e| invalid(format!("{what}: {e}")))
}

/// A stack of poses: `(N, 4, 4)`, `(N, 7)`, or a single `(4, 4)` / `(7,)`.
fn poses(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Pose>> {
    let a = array(obj, what)?;
    let a = a.as_standard_layout();
    let flat = a.as_slice().expect("standard layout");
    let shape = a.shape();
    let (n, each): (usize, &[usize]) = match shape {
        [4, 4] | [7] => (1, shape),
        [n, 4, 4] => (*n, &shape[1..]),
        [n, 7] => (*n, &shape[1..]),
        _ => {
            return Err(invalid(format!(
                "{what}: shape {shape:?}, expected (N, 4, 4), (N, 7), (4, 4) or (7,)"
            )));
        }
    };
    let size: usize = each.iter().product();
    (0..n)
        .map(|i| pose_of(&flat[i * size..(i + 1) * size], each, what))
        .collect()
}

/// One pose (a `(4, 4)` matrix or a `(7,)` vector).
fn pose(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Pose> {
    let p = poses(obj, what)?;
    match p.as_slice() {
        [one] => Ok(*one),
        _ => Err(invalid(format!(
            "{what}: one pose expected, got {}",
            p.len()
        ))),
    }
}

fn matrix<'py>(py: Python<'py>, p: &Pose) -> Bound<'py, PyAny> {
    let m = nmf_core::se3::pose_to_matrix(p);
    Array2::from_shape_fn((4, 4), |(r, c)| m[r][c])
        .into_pyarray(py)
        .into_any()
}

fn vec1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyAny> {
    Array1::from(v).into_pyarray(py).into_any()
}

/// A robot arm: the built-in Franka Panda with the Franka hand, or one from a URDF.
#[pyclass(frozen, module = "nmf")]
struct Robot {
    inner: nmf_robot::Robot,
    /// Joint acceleration limits the controller keeps to (the Panda's datasheet; a URDF
    /// robot's must be given to the controller).
    acceleration_limits: Option<Vec<f64>>,
}

#[pymethods]
impl Robot {
    /// The built-in Franka Panda with the Franka hand (TCP between the fingertips).
    #[staticmethod]
    fn panda() -> Robot {
        Robot {
            inner: nmf_robot::Robot::panda(),
            acceleration_limits: Some(nmf_robot::PANDA_ACCELERATION_LIMITS.to_vec()),
        }
    }

    /// A robot from a URDF file; `tip` names the TCP link (default: the chain's end);
    /// `gripper_mount` (a pose: the gripper frame in the tip link's frame) mounts the
    /// Franka hand there, as the CLI's `[robot] gripper_mount`; `packages`: directories
    /// where `package://` meshes are looked for first, as `[robot] packages`.
    #[staticmethod]
    #[pyo3(signature = (path, tip = None, gripper_mount = None, packages = None))]
    fn from_urdf(
        path: PathBuf,
        tip: Option<String>,
        gripper_mount: Option<&Bound<'_, PyAny>>,
        packages: Option<Vec<PathBuf>>,
    ) -> PyResult<Robot> {
        let meshes = nmf_robot::MeshPaths::for_urdf(&path, &packages.unwrap_or_default());
        let mut inner =
            nmf_robot::Robot::from_urdf_file_in(&path, tip.as_deref(), &meshes).map_err(error)?;
        if let Some(m) = gripper_mount {
            inner
                .mount_gripper(pose(m, "gripper_mount")?, &Gripper::default())
                .map_err(error)?;
        }
        Ok(Robot {
            inner,
            acceleration_limits: None,
        })
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Number of movable joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joints().iter().map(|j| j.name.clone()).collect()
    }

    /// Position limits (rad or m; ±inf for a continuous joint).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec1(py, self.inner.joints().iter().map(|j| j.lower).collect())
    }

    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec1(py, self.inner.joints().iter().map(|j| j.upper).collect())
    }

    /// Velocity limits (rad/s or m/s).
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec1(py, self.inner.joints().iter().map(|j| j.velocity).collect())
    }

    /// The home configuration.
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec1(py, self.inner.home().to_vec())
    }

    /// Warnings of the URDF load (skipped geometry, assumed limits).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings().to_vec()
    }

    /// The TCP pose (world frame, `(4, 4)`) at joint positions `q`.
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.configuration(q, "q")?;
        Ok(matrix(py, &self.inner.tcp(&q)))
    }

    /// The TCP's geometric Jacobian at `q`, `(6, dof)`: linear rows first, world frame.
    fn jacobian<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.configuration(q, "q")?;
        let j = self.inner.jacobian(&q);
        Ok(Array2::from_shape_fn((6, q.len()), |(r, c)| j[(r, c)])
            .into_pyarray(py)
            .into_any())
    }

    /// Joint positions whose TCP reaches `target` (a pose), from `seed_q` (default
    /// home) and then random restarts drawn with `seed`: a dict with `q`, `success`,
    /// `position_error` (m) and `rotation_error` (rad).
    #[pyo3(signature = (target, seed_q = None, seed = 0))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        target: &Bound<'py, PyAny>,
        seed_q: Option<&Bound<'py, PyAny>>,
        seed: u64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = pose(target, "target")?;
        let seed_q = match seed_q {
            Some(s) => self.configuration(s, "seed_q")?,
            None => self.inner.home().to_vec(),
        };
        let options = nmf_robot::IkOptions {
            seed,
            ..Default::default()
        };
        let r = py.detach(|| self.inner.ik(&target, &seed_q, &options));
        let d = PyDict::new(py);
        d.set_item("q", vec1(py, r.q))?;
        d.set_item("success", r.success)?;
        d.set_item("position_error", r.position_error)?;
        d.set_item("rotation_error", r.rotation_error)?;
        Ok(d)
    }
}

impl Robot {
    fn configuration(&self, q: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
        let q = vector(q, what, self.inner.dof())?;
        self.inner
            .check_configuration(&q)
            .map_err(|e| invalid(format!("{what}: {e}")))?;
        Ok(q)
    }
}

/// A trained model directory (`nmf train`'s output): the path-length and collision
/// fields.
// The model's data is boxed here and below: some of it is aligned beyond the 16 bytes
// CPython guarantees for an object's memory, and a `#[pyclass]` holds its value inline.
#[pyclass(frozen, module = "nmf")]
struct Model {
    field: Box<nmf_model::ValueField>,
}

/// The fields with one object's point cloud encoded: `query` answers for poses of the
/// gripper in that object's frame.
#[pyclass(frozen, module = "nmf")]
struct Embedded {
    embedded: Box<nmf_model::Embedded>,
    normalisation: nmf_model::data::Normalisation,
}

/// The object a model is asked about: a name or mesh path (with its scale), or else
/// the one the model was trained on.
fn object_for(
    field: &nmf_model::ValueField,
    object: Option<String>,
    scale: f64,
) -> PyResult<Object> {
    let (name, scale) = match object {
        Some(o) => (o, scale),
        None => field.training_object(),
    };
    Object::resolve(&name, scale).map_err(error)
}

#[pymethods]
impl Model {
    /// Loads and checks a model directory (its checksums, its architecture).
    #[staticmethod]
    fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Model> {
        let field = py
            .detach(|| nmf_model::ValueField::load(&dir))
            .map_err(error)?;
        Ok(Model {
            field: Box::new(field),
        })
    }

    /// The object the model was trained on (its first dataset's): name and scale.
    #[getter]
    fn object(&self) -> (String, f64) {
        self.field.training_object()
    }

    /// The fields with an object's cloud encoded: `cloud` (an `(M, 3)` array of surface
    /// points, object frame, m) if given, else the cloud sampled (with `seed`) from
    /// `object` (a built-in name or a mesh path, times `scale`), else from the object the
    /// model was trained on.
    #[pyo3(signature = (cloud = None, object = None, scale = 1.0, seed = 0))]
    fn embed(
        &self,
        py: Python<'_>,
        cloud: Option<&Bound<'_, PyAny>>,
        object: Option<String>,
        scale: f64,
        seed: u64,
    ) -> PyResult<Embedded> {
        let embedded = match cloud {
            Some(c) => {
                let a = array(c, "cloud")?;
                if a.ndim() != 2 || a.shape()[1] != 3 || a.shape()[0] == 0 {
                    return Err(invalid(format!(
                        "cloud: shape {:?}, expected (M, 3) with M > 0",
                        a.shape()
                    )));
                }
                if a.iter().any(|v| !v.is_finite()) {
                    return Err(invalid("cloud: not finite"));
                }
                let points: Vec<[f32; 3]> = a
                    .rows()
                    .into_iter()
                    .map(|r| [r[0] as f32, r[1] as f32, r[2] as f32])
                    .collect();
                py.detach(|| self.field.embed(&points)).map_err(error)?
            }
            None => {
                let o = object_for(&self.field, object, scale)?;
                py.detach(|| self.field.embed_object(&o, seed))
                    .map_err(error)?
            }
        };
        Ok(Embedded {
            embedded: Box::new(embedded),
            normalisation: self.field.description.normalisation.clone(),
        })
    }

    /// `embed(...)` then `query(poses)`, in one call.
    #[pyo3(signature = (poses, cloud = None, object = None, scale = 1.0, seed = 0))]
    #[allow(clippy::too_many_arguments)]
    fn query<'py>(
        &self,
        py: Python<'py>,
        poses: &Bound<'py, PyAny>,
        cloud: Option<&Bound<'py, PyAny>>,
        object: Option<String>,
        scale: f64,
        seed: u64,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.embed(py, cloud, object, scale, seed)?.query(py, poses)
    }
}

#[pymethods]
impl Embedded {
    /// The fields at gripper poses in the object frame: a dict of `path_length` (m),
    /// `collision` (probability) and `in_training_region` (bool; outside, the answers
    /// are extrapolation), each of shape `(N,)`.
    fn query<'py>(
        &self,
        py: Python<'py>,
        poses: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let poses = self::poses(poses, "poses")?;
        let answers = py
            .detach(|| nmf_model::answer(&self.embedded, &self.normalisation, &poses))
            .map_err(error)?;
        let d = PyDict::new(py);
        let column = |f: &dyn Fn(&nmf_model::Answer) -> f64| {
            Array1::from_iter(answers.iter().map(f)).into_pyarray(py)
        };
        d.set_item(
            "path_length",
            column(&|a| f64::from(a.prediction.path_length)),
        )?;
        d.set_item("collision", column(&|a| f64::from(a.prediction.collision)))?;
        let inside: Vec<bool> = answers.iter().map(|a| a.in_training_region).collect();
        d.set_item("in_training_region", Array1::from(inside).into_pyarray(py))?;
        Ok(d)
    }
}

/// The controller's configuration: the CLI config's `[mpc]`, `[cost]` and `[reach]` (how
/// `grasp_error` measures) sections, and the joint acceleration limits (`[robot]
/// acceleration_limits`); other sections of a
/// CLI config file are left to the stages they belong to.
#[derive(Default, Deserialize)]
#[serde(default)]
struct ControllerConfig {
    mpc: MppiConfig,
    cost: CostConfig,
    robot: RobotLimits,
    reach: nmf_sim::ReachConfig,
}

#[derive(Default, Deserialize)]
#[serde(default)]
struct RobotLimits {
    acceleration_limits: Option<Vec<f64>>,
}

/// A configuration as Python gives it: a dict of the TOML file's tables, or a file path.
enum ConfigSource {
    Tables(serde_json::Value),
    File(PathBuf),
}

fn config_source(config: Option<&Bound<'_, PyAny>>) -> PyResult<Option<ConfigSource>> {
    let Some(config) = config else {
        return Ok(None);
    };
    if let Ok(d) = config.cast::<PyDict>() {
        let json: String = config
            .py()
            .import("json")?
            .call_method1("dumps", (d,))?
            .extract()?;
        let value =
            serde_json::from_str(&json).map_err(|e| Error::new_err(format!("config: {e}")))?;
        return Ok(Some(ConfigSource::Tables(value)));
    }
    let path: PathBuf = config
        .extract()
        .map_err(|_| invalid("config: a dict or the path of a TOML file"))?;
    Ok(Some(ConfigSource::File(path)))
}

fn controller_config(config: Option<&Bound<'_, PyAny>>) -> PyResult<ControllerConfig> {
    match config_source(config)? {
        None => Ok(ControllerConfig::default()),
        Some(ConfigSource::Tables(value)) => {
            serde_json::from_value(value).map_err(|e| Error::new_err(format!("config: {e}")))
        }
        Some(ConfigSource::File(path)) => {
            let text = std::fs::read_to_string(&path)
                .map_err(|e| Error::new_err(format!("{}: {e}", path.display())))?;
            toml::from_str(&text).map_err(|e| Error::new_err(format!("{}: {e}", path.display())))
        }
    }
}

/// The grasp controller as a robot loop calls it: one `step` per control period
/// (`dt`, 20 ms at the defaults) with the measured joint state and the object's observed
/// pose, returning the command. MPPI on the learned grasp cost of `model`, or, with
/// `"oracle"`, pose reaching to the closest ground-truth grasp of the object.
#[pyclass(module = "nmf")]
struct Controller {
    bench: Box<nmf_sim::Bench>,
    mpc: Box<Mppi>,
    field: Option<Box<nmf_model::Embedded>>,
    /// The object's pose at the last step (to estimate its velocity when none is given).
    observed: Option<Pose>,
    reach: nmf_sim::ReachConfig,
}

#[pymethods]
impl Controller {
    /// `model`: a `Model` or `"oracle"`. `robot`: default `Robot.panda()`. `object`: a
    /// built-in name or a mesh path (default: the model's object; the oracle needs one),
    /// resting on the table in its most likely stable pose. `config`: a dict or a TOML
    /// file path with the CLI's `[mpc]` and `[cost]` sections (and `[robot]
    /// acceleration_limits`, needed for a URDF robot). `seed`: the noise's and the
    /// cloud's seed.
    #[new]
    #[pyo3(signature = (model, robot = None, object = None, scale = 1.0, config = None, seed = 0))]
    fn new(
        py: Python<'_>,
        model: &Bound<'_, PyAny>,
        robot: Option<PyRef<'_, Robot>>,
        object: Option<String>,
        scale: f64,
        config: Option<&Bound<'_, PyAny>>,
        seed: u64,
    ) -> PyResult<Controller> {
        let model = if let Ok(m) = model.cast::<Model>() {
            Some(m.clone())
        } else if model.extract::<String>().is_ok_and(|s| s == "oracle") {
            None
        } else {
            return Err(invalid("model: a Model or \"oracle\""));
        };
        let object = match (&model, object) {
            (Some(m), o) => object_for(&m.get().field, o, scale)?,
            (None, Some(o)) => Object::resolve(&o, scale).map_err(error)?,
            (None, None) => {
                return Err(invalid(
                    "object: the oracle needs the object's name or mesh",
                ));
            }
        };
        let config = controller_config(config)?;
        config.reach.validate().map_err(error)?;
        let (robot, panda_limits) = match robot {
            Some(r) => (r.inner.clone(), r.acceleration_limits.clone()),
            None => (
                nmf_robot::Robot::panda(),
                Some(nmf_robot::PANDA_ACCELERATION_LIMITS.to_vec()),
            ),
        };
        let limits = config
            .robot
            .acceleration_limits
            .or(panda_limits)
            .ok_or_else(|| {
                invalid("config: a URDF robot needs [robot] acceleration_limits, one per joint")
            })?;
        let mut mppi = config.mpc;
        mppi.seed = seed;
        let gripper_link = robot.link_index("nmf_gripper");
        let field = match &model {
            Some(m) => {
                let f = &m.get().field;
                Some(py.detach(|| f.embed_object(&object, seed)).map_err(error)?)
            }
            None => None,
        };
        py.detach(move || {
            let bench = nmf_sim::Bench::new(
                object,
                0,
                Gripper::default(),
                &nmf_grasp::GraspConfig::default(),
                robot,
                limits.clone(),
                gripper_link,
                nmf_robot::IkOptions::default(),
            )
            .map_err(error)?;
            let mpc = Mppi::new(&bench.robot, &limits, mppi, config.cost).map_err(error)?;
            Ok(Controller {
                bench: Box::new(bench),
                mpc: Box::new(mpc),
                field: field.map(Box::new),
                observed: None,
                reach: config.reach,
            })
        })
    }

    /// The control period (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.mpc.config().dt
    }

    /// The object resting on the table at the world origin (`(4, 4)`): its pose is
    /// `translation @ rotation_about_z @ rest` wherever it lies.
    #[getter]
    fn rest<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        matrix(py, &self.bench.rest)
    }

    /// Forgets the warm-started plan and the last observation (a new reach).
    fn reset(&mut self) {
        self.mpc.reset();
        self.observed = None;
    }

    /// One control step from the measured joint state (`q`, `qd`) and the object's
    /// observed pose (world; `object_velocity` in m/s if known, else estimated from the
    /// last step's pose when `[cost] predict_motion` is on). Returns a dict: `q`, `qd`
    /// (the state to be at after `dt`), `qdd` (the acceleration that gets there),
    /// `cost` (the best sample's) and `mean_cost`, `path_length` and `collision` (the
    /// learned fields at the measured state; None for the oracle), `limited`,
    /// `discarded`, `seconds` and `task_seconds` (the step's wall time, the model's
    /// part).
    #[pyo3(signature = (q, qd, object_pose, object_velocity = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        object_pose: &Bound<'py, PyAny>,
        object_velocity: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let dof = self.bench.robot.dof();
        let state = State {
            q: vector(q, "q", dof)?,
            qd: vector(qd, "qd", dof)?,
        };
        let object_pose = pose(object_pose, "object_pose")?;
        let velocity = match object_velocity {
            Some(v) => Vector3::from_vec(vector(v, "object_velocity", 3)?),
            None => match self.observed {
                Some(before) if self.mpc.costs().predict_motion => {
                    (object_pose.translation.vector - before.translation.vector) / self.dt()
                }
                _ => Vector3::zeros(),
            },
        };
        self.observed = Some(object_pose);
        let controller = match &self.field {
            Some(f) => nmf_sim::Controller::Learned(f),
            None => nmf_sim::Controller::Oracle,
        };
        let (bench, mpc) = (&self.bench, &mut self.mpc);
        let c = py.detach(|| bench.control(mpc, &controller, &state, &object_pose, &velocity));
        let d = PyDict::new(py);
        d.set_item("q", vec1(py, c.q))?;
        d.set_item("qd", vec1(py, c.qd))?;
        d.set_item("qdd", vec1(py, c.qdd))?;
        d.set_item("cost", c.best_cost)?;
        d.set_item("mean_cost", c.mean_cost)?;
        d.set_item("path_length", c.predicted.map(|p| f64::from(p.path_length)))?;
        d.set_item("collision", c.predicted.map(|p| f64::from(p.collision)))?;
        d.set_item("limited", c.limited)?;
        d.set_item("discarded", c.discarded)?;
        d.set_item("seconds", c.seconds)?;
        d.set_item("task_seconds", c.task_seconds)?;
        Ok(d)
    }

    /// The closest ground-truth grasp to the hand at `q` with the object at
    /// `object_pose` (by path length, or as `[reach] closest` says): a dict of `grasp` (its
    /// index), `translation_error` (m, between the TCPs), `rotation_error_deg` and
    /// `path_length` (m) — the reach errors of `nmf eval reach`.
    fn grasp_error<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        object_pose: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let q = vector(q, "q", self.bench.robot.dof())?;
        let object_pose = pose(object_pose, "object_pose")?;
        let (bench, reach) = (&self.bench, &self.reach);
        let e = py.detach(|| bench.grasp_error(&q, &object_pose, reach));
        let d = PyDict::new(py);
        d.set_item("grasp", e.grasp)?;
        d.set_item("translation_error", e.translation)?;
        d.set_item("rotation_error_deg", e.rotation_deg)?;
        d.set_item("path_length", e.path_length)?;
        Ok(d)
    }
}

/// The pipeline's configuration from a dict (the TOML file's tables as dicts) or the
/// path of a TOML file; `None`: the defaults. Checked as `nmf config --check` checks it.
fn pipeline_config(config: Option<&Bound<'_, PyAny>>) -> PyResult<nmf_pipeline::Config> {
    match config_source(config)? {
        None => Ok(nmf_pipeline::Config::default()),
        Some(ConfigSource::Tables(value)) => {
            let text = toml::Table::try_from(value)
                .and_then(|t| toml::to_string(&t))
                .map_err(|e| Error::new_err(format!("config: not a TOML table: {e}")))?;
            nmf_pipeline::Config::parse(&text)
                .map_err(|e| Error::new_err(format!("config: {}", nmf_core::explain(&e))))
        }
        Some(ConfigSource::File(path)) => nmf_pipeline::Config::load(&path).map_err(error),
    }
}

/// A stage's typed result as Python objects (its JSON form: dicts, lists, numbers).
fn to_python<'py, T: serde::Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(error)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Runs a stage with the configuration given (outside the GIL) and returns its result as
/// Python objects.
fn stage<'py, Q: Send + Sync, R: serde::Serialize + Send>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    request: Q,
    run: impl FnOnce(&nmf_pipeline::Config, &Q) -> nmf_pipeline::Result<R> + Send,
) -> PyResult<Bound<'py, PyAny>> {
    let config = pipeline_config(config)?;
    let r = py.detach(|| run(&config, &request)).map_err(error)?;
    to_python(py, &r)
}

fn object_ref(name: Option<String>, scale: f64) -> Option<nmf_pipeline::ObjectRef> {
    name.map(|n| nmf_pipeline::ObjectRef::new(n, scale))
}

fn mode(name: &str) -> PyResult<nmf_sim::Mode> {
    match name {
        "static" => Ok(nmf_sim::Mode::Static),
        "dynamic" | "moving" => Ok(nmf_sim::Mode::Dynamic),
        _ => Err(invalid(format!(
            "mode: {name:?}, expected \"static\" or \"dynamic\""
        ))),
    }
}

fn cloud(name: &str) -> PyResult<nmf_pipeline::eval::CloudSource> {
    match name {
        "surface" => Ok(nmf_pipeline::eval::CloudSource::Surface),
        "camera" => Ok(nmf_pipeline::eval::CloudSource::Camera),
        _ => Err(invalid(format!(
            "cloud: {name:?}, expected \"surface\" or \"camera\""
        ))),
    }
}

/// `nmf grasps`: the grasps of `object` in a stable pose and its anchor goals, written
/// to `out` (JSON). Returns the counts (grasps, anchors, goals, …).
#[pyfunction]
#[pyo3(signature = (object, out, config = None, scale = 1.0, stable_pose = None, anchors = None, seed = None, physics = false))]
#[allow(clippy::too_many_arguments)]
fn grasps<'py>(
    py: Python<'py>,
    object: String,
    out: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    scale: f64,
    stable_pose: Option<usize>,
    anchors: Option<usize>,
    seed: Option<u64>,
    physics: bool,
) -> PyResult<Bound<'py, PyAny>> {
    stage(
        py,
        config,
        nmf_pipeline::grasps::GraspsRequest {
            object: nmf_pipeline::ObjectRef::new(object, scale),
            stable_pose,
            anchors,
            seed,
            out,
            physics,
        },
        nmf_pipeline::grasps::grasps,
    )
}

/// `nmf generate`: a trajectory dataset of `object` in the directory `out`. `shard`:
/// `(index, count)`. Returns the manifest's counts, the goals' count, the files and the
/// time taken.
#[pyfunction]
#[pyo3(signature = (object, out, config = None, scale = 1.0, trajectories = None, planner = None, shard = None, resume = false, threads = None, seed = None))]
#[allow(clippy::too_many_arguments)]
fn generate<'py>(
    py: Python<'py>,
    object: String,
    out: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    scale: f64,
    trajectories: Option<u64>,
    planner: Option<String>,
    shard: Option<(u64, u64)>,
    resume: bool,
    threads: Option<usize>,
    seed: Option<u64>,
) -> PyResult<Bound<'py, PyAny>> {
    let planner = match planner.as_deref() {
        None => None,
        Some("rrt") => Some(nmf_plan::PlannerKind::Rrt),
        Some("rrt-connect") => Some(nmf_plan::PlannerKind::RrtConnect),
        Some(p) => {
            return Err(invalid(format!(
                "planner: {p:?}, expected \"rrt\" or \"rrt-connect\""
            )));
        }
    };
    let shard = match shard {
        None => nmf_data::Shard::WHOLE,
        Some((i, n)) => nmf_data::Shard::parse(&format!("{i}/{n}")).map_err(error)?,
    };
    let request = nmf_pipeline::generate::GenerateRequest {
        object: nmf_pipeline::ObjectRef::new(object, scale),
        trajectories,
        out,
        planner,
        shard,
        resume,
        threads,
        seed,
    };
    stage(py, config, request, |config, request| {
        let r = nmf_pipeline::generate::generate(config, request)?;
        Ok(serde_json::json!({
            "out": request.out,
            "counts": r.manifest.counts,
            "goals": r.manifest.goals.len(),
            "files": r.manifest.files.keys().collect::<Vec<_>>(),
            "seconds": r.seconds,
        }))
    })
}

/// `nmf train`: both fields trained on the datasets `data` (a path or a list of them),
/// checkpointed in `out` after every epoch. Returns the model's description (epochs,
/// steps, every epoch's metrics, …); `Model.load(out)` loads it.
#[pyfunction]
#[pyo3(signature = (data, out, config = None, epochs = None, resume = false, devices = None, seed = None))]
#[allow(clippy::too_many_arguments)]
fn train<'py>(
    py: Python<'py>,
    data: &Bound<'py, PyAny>,
    out: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    epochs: Option<usize>,
    resume: bool,
    devices: Option<Vec<String>>,
    seed: Option<u64>,
) -> PyResult<Bound<'py, PyAny>> {
    let data: Vec<PathBuf> = match data.extract::<PathBuf>() {
        Ok(d) => vec![d],
        Err(_) => data
            .extract()
            .map_err(|_| invalid("data: a dataset directory or a list of them"))?,
    };
    let request = nmf_pipeline::train::TrainRequest {
        data,
        out,
        epochs,
        resume,
        devices: devices.unwrap_or_default(),
        seed,
    };
    stage(py, config, request, nmf_pipeline::train::train)
}

/// `nmf eval reach`: reaching episodes with the learned cost of the model in `model`
/// (a directory) or, with `oracle`, pose reaching on `object`; files in `out`. `mode`:
/// "static" or "dynamic"; `cloud`: "surface" or "camera" (the depth camera's view, as
/// `--cloud`). Returns the run's summary and the control step's timing.
#[pyfunction]
#[pyo3(signature = (out, model = None, object = None, scale = 1.0, mode = "static", episodes = 50, steps = None, seed = None, oracle = false, cloud = "surface", config = None))]
#[allow(clippy::too_many_arguments)]
fn eval_reach<'py>(
    py: Python<'py>,
    out: PathBuf,
    model: Option<PathBuf>,
    object: Option<String>,
    scale: f64,
    mode: &str,
    episodes: usize,
    steps: Option<usize>,
    seed: Option<u64>,
    oracle: bool,
    cloud: &str,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    stage(
        py,
        config,
        nmf_pipeline::eval::ReachRequest {
            model,
            object: object_ref(object, scale),
            mode: self::mode(mode)?,
            episodes,
            steps,
            seed,
            out,
            oracle,
            cloud: self::cloud(cloud)?,
            record: false,
        },
        nmf_pipeline::eval::reach,
    )
}

/// `nmf eval grasp`: grasp trials in physics on the models' objects (or `objects`, names
/// or mesh paths), learned and oracle (only the oracle with `oracle`); files in `out`.
/// `cloud` as in [`eval_reach`]; `unseen`: the one model on every object, also those it
/// was not trained on. Returns table.json's content.
#[pyfunction]
#[pyo3(signature = (out, models = Vec::new(), objects = Vec::new(), trials = 10, mode = "static", seed = None, oracle = false, no_oracle = false, cloud = "surface", unseen = false, config = None))]
#[allow(clippy::too_many_arguments)]
fn eval_grasp<'py>(
    py: Python<'py>,
    out: PathBuf,
    models: Vec<PathBuf>,
    objects: Vec<String>,
    trials: usize,
    mode: &str,
    seed: Option<u64>,
    oracle: bool,
    no_oracle: bool,
    cloud: &str,
    unseen: bool,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    stage(
        py,
        config,
        nmf_pipeline::eval::GraspRequest {
            models,
            objects: objects
                .into_iter()
                .map(|o| nmf_pipeline::ObjectRef::new(o, 1.0))
                .collect(),
            trials,
            seed,
            out,
            oracle,
            no_oracle,
            mode: self::mode(mode)?,
            cloud: self::cloud(cloud)?,
            unseen,
        },
        nmf_pipeline::eval::grasp,
    )
}

/// `nmf costmap`: the model's learned path length over the table plane in one grasp's
/// orientation, as a PNG in `out`. Returns what the map shows.
#[pyfunction]
#[pyo3(signature = (model, out, object = None, scale = 1.0, grasp = 0, extent = 0.25, cells = 100, seed = None, config = None))]
#[allow(clippy::too_many_arguments)]
fn costmap<'py>(
    py: Python<'py>,
    model: PathBuf,
    out: PathBuf,
    object: Option<String>,
    scale: f64,
    grasp: usize,
    extent: f64,
    cells: usize,
    seed: Option<u64>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    stage(
        py,
        config,
        nmf_pipeline::costmap::CostmapRequest {
            model,
            object: object_ref(object, scale),
            grasp,
            extent,
            cells,
            seed,
            out,
        },
        nmf_pipeline::costmap::costmap,
    )
}

/// `nmf demo`: the whole pipeline on one object into `out` (grasps, dataset, training,
/// reaching, grasp trials, cost map) and its report; an interrupted demo continues.
/// Returns the report's paths and the time taken.
#[pyfunction]
#[pyo3(signature = (out = PathBuf::from("nmf-demo"), object = "box_a".to_string(), trajectories = 15_000, epochs = 2, episodes = 2, steps = 300, trials = 3, seed = None, config = None))]
#[allow(clippy::too_many_arguments)]
fn demo<'py>(
    py: Python<'py>,
    out: PathBuf,
    object: String,
    trajectories: u64,
    epochs: usize,
    episodes: usize,
    steps: usize,
    trials: usize,
    seed: Option<u64>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let request = nmf_pipeline::demo::DemoRequest {
        out,
        object,
        trajectories,
        epochs,
        episodes,
        steps,
        trials,
        seed,
    };
    stage(py, config, request, nmf_pipeline::demo::demo)
}

/// `nmf config`: the configuration a dict or TOML file gives, checked, as a dict of its
/// tables (every field, the defaults filled in).
#[pyfunction]
#[pyo3(signature = (config = None))]
fn check_config<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    to_python(py, &pipeline_config(config)?)
}

#[pymodule]
fn _nmf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(grasps, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(eval_reach, m)?)?;
    m.add_function(wrap_pyfunction!(eval_grasp, m)?)?;
    m.add_function(wrap_pyfunction!(costmap, m)?)?;
    m.add_function(wrap_pyfunction!(demo, m)?)?;
    m.add_function(wrap_pyfunction!(check_config, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add_class::<Robot>()?;
    m.add_class::<Model>()?;
    m.add_class::<Embedded>()?;
    m.add_class::<Controller>()?;
    Ok(())
}
