"""Neural Motion Fields from Python.

The learned path-length and collision fields of a model trained by ``nmf train``
(:class:`Model`, :class:`Embedded`), the robot's kinematics (:class:`Robot`) and the grasp
controller a 50 Hz robot loop calls (:class:`Controller`). Poses are ``(4, 4)``
homogeneous matrices or ``(7,)`` vectors ``[x, y, z, qw, qx, qy, qz]`` (metres), one or a
stack; arrays are numpy float64. Errors of nmf (a bad file, configuration or parameter)
raise :class:`Error` with the message the command line prints; malformed arrays raise
``ValueError``.
"""

from ._nmf import Controller, Embedded, Error, Model, Robot

__all__ = ["Controller", "Embedded", "Error", "Model", "Robot"]
