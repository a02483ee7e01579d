"""Neural Motion Fields from Python.

The learned path-length and collision fields of a model trained by ``nmf train``
(:class:`Model`, :class:`Embedded`), the robot's kinematics (:class:`Robot`) and the grasp
controller a 50 Hz robot loop calls (:class:`Controller`), and the pipeline's stages
(:func:`grasps`, :func:`generate`, :func:`train`, :func:`eval_reach`, :func:`eval_grasp`,
:func:`costmap`, :func:`demo`) with the command line's configuration, a dict of its
tables or the path of a TOML file (:func:`check_config` shows what one gives). Poses are
``(4, 4)`` homogeneous matrices or ``(7,)`` vectors ``[x, y, z, qw, qx, qy, qz]`` (metres), one or a
stack; arrays are numpy float64. Errors of nmf (a bad file, configuration or parameter)
raise :class:`Error` with the message the command line prints; malformed arrays raise
``ValueError``.
"""

from ._nmf import (
    Controller,
    Embedded,
    Error,
    Model,
    Robot,
    check_config,
    costmap,
    demo,
    eval_grasp,
    eval_reach,
    generate,
    grasps,
    train,
)

__all__ = [
    "Controller",
    "Embedded",
    "Error",
    "Model",
    "Robot",
    "check_config",
    "costmap",
    "demo",
    "eval_grasp",
    "eval_reach",
    "generate",
    "grasps",
    "train",
]
