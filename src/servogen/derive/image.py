"""Camera and image-space model (3)–(16) of a two-joint planar arm (SymPy).

``y = alpha_l R_phi (x - [o1, o2]) + [u0, v0]`` with ``alpha_l = alpha lambda/(o3 - lambda)``
and ``R_phi = [[cos, sin], [sin, -cos]]`` (its own inverse). The image-space model is the
joint-space one multiplied by ``R_phi J^-T`` with the joint rates mapped from image
rates by (64); its regressors are linear in the same base parameters ``theta``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from servogen.camera_layout import CAMERA_NAMES
from servogen.derive.model import JointModel
from servogen.errors import NotImagePlanar

CAM_NAMES = tuple("lambda" if c == "focal" else c for c in CAMERA_NAMES)
"""The camera vector's entries (``servogen.camera_layout``) as the derivation names them:
the paper's ``lambda`` for the focal length."""



def require_image_model(model: JointModel) -> None:
    """Refuse a robot that is not a two-joint planar arm.

    Parameters
    ----------
    model : servogen.derive.model.JointModel
        The joint-space model.

    Raises
    ------
    NotImagePlanar
        Another arm.
    """
    r = model.robot
    if r.kind != "planar" or r.n != 2:
        raise NotImagePlanar(
            f"robot {r.name!r} is a {r.n}-joint {r.kind} arm: the image-space model "
            "(docs/algorithm.md §3) is defined for two-joint planar arms only"
        )


def R_phi(phi: sp.Expr | float) -> sp.Matrix:
    """The camera rotation ``R_phi`` (3) in SymPy.

    Parameters
    ----------
    phi : sympy.Expr or float
        The rotation.

    Returns
    -------
    sympy.Matrix
        2 x 2.
    """
    return sp.Matrix([[sp.cos(phi), sp.sin(phi)], [sp.sin(phi), -sp.cos(phi)]])


@dataclass
class ImageModel:
    """Image-space quantities of a two-joint planar arm.

    Symbols: ``cam`` (8), image rates ``v`` (plays ``y'``) and ``a`` (plays ``y''``).
    Matrices are in the *standard* parameters like :class:`JointModel`; use
    ``model.in_pi`` / ``model.numeric`` to export them.

    Parameters
    ----------
    model : servogen.derive.model.JointModel
        The joint-space model of a two-joint planar arm.
    """

    model: JointModel

    def __post_init__(self):
        require_image_model(self.model)

    @cached_property
    def cam(self) -> sp.Matrix:
        return sp.Matrix(sp.symbols(" ".join(f"cam_{c}" for c in CAM_NAMES), real=True))

    @cached_property
    def v(self) -> sp.Matrix:
        return sp.Matrix(sp.symbols("v1 v2", real=True))

    @cached_property
    def a(self) -> sp.Matrix:
        return sp.Matrix(sp.symbols("a1 a2", real=True))

    @property
    def alpha_l(self) -> sp.Expr:
        al, focal, o3 = self.cam[0], self.cam[1], self.cam[2]
        return al * focal / (o3 - focal)

    @property
    def R(self) -> sp.Matrix:
        return R_phi(self.cam[3])

    @cached_property
    def y(self) -> sp.Matrix:
        """(3) image of the target."""
        c = self.cam
        return self.alpha_l * self.R * (self.model.x - sp.Matrix([c[4], c[5]])) + sp.Matrix([c[6], c[7]])

    @cached_property
    def image_jacobian(self) -> sp.Matrix:
        """(6) y' = alpha_l R_phi J q'."""
        return self.alpha_l * self.R * self.model.J

    @cached_property
    def Jinv(self) -> sp.Matrix:
        J = self.model.J
        det = sp.factor(J.det())
        adj = sp.Matrix([[J[1, 1], -J[0, 1]], [-J[1, 0], J[0, 0]]])
        return adj / det

    def joint_rate(self, v: sp.Matrix) -> sp.Matrix:
        """(64) q' = (1/alpha_l) J^-1 R_phi y'.

        Parameters
        ----------
        v : sympy.Matrix
            An image rate.

        Returns
        -------
        sympy.Matrix
            ``q'``.
        """
        return self.Jinv * self.R * v / self.alpha_l

    def Jinv_dot(self, qd: sp.Matrix) -> sp.Matrix:
        """d/dt J^-1 = -J^-1 J' J^-1 along q'.

        Parameters
        ----------
        qd : sympy.Matrix
            Joint velocities.

        Returns
        -------
        sympy.Matrix
            ``d/dt J^-1``.
        """
        m = self.model
        Jd = m.Jd.xreplace(dict(zip(m.sym.qd, qd)))
        return -self.Jinv * Jd * self.Jinv

    def joint_accel(self, v: sp.Matrix, a: sp.Matrix) -> sp.Matrix:
        """q'' = (1/alpha_l) [J^-1 R y'' + (d/dt J^-1) R y'].

        Parameters
        ----------
        v, a : sympy.Matrix
            Image rate and acceleration.

        Returns
        -------
        sympy.Matrix
            ``q''``.
        """
        qd = self.joint_rate(v)
        return (self.Jinv * self.R * a + self.Jinv_dot(qd) * self.R * v) / self.alpha_l

    # ---- (12)–(15), in the standard parameters -----------------------------------------
    @cached_property
    def _left(self) -> sp.Matrix:
        return self.R * self.Jinv.T  # R_phi J^-T

    @cached_property
    def H_y(self) -> sp.Matrix:
        """(12) H_y = (1/alpha_l) R J^-T H J^-1 R."""
        return self._left * self.model.H * self.Jinv * self.R / self.alpha_l

    @cached_property
    def C_y(self) -> sp.Matrix:
        """(13) with §9's sign: C_y(q, y') = (1/alpha_l) R J^-T [C(q, q') J^-1 + H d/dt(J^-1)] R."""
        m = self.model
        qd = self.joint_rate(self.v)
        Cq = m.C.xreplace(dict(zip(m.sym.qd, qd)))
        return self._left * (Cq * self.Jinv + m.H * self.Jinv_dot(qd)) * self.R / self.alpha_l

    @cached_property
    def D_y(self) -> sp.Matrix:
        """(14) D_y = (1/alpha_l) R J^-T D J^-1 R."""
        return self._left * self.model.D * self.Jinv * self.R / self.alpha_l

    @cached_property
    def g_y(self) -> sp.Matrix:
        """(15) g_y = R J^-T g."""
        return self._left * self.model.g

    # ---- regressors, linear in theta -----------------------------------------------------
    def _Y_at(self, qd: sp.Matrix, qdd: sp.Matrix) -> sp.Matrix:
        m = self.model
        return m.Y.xreplace({**dict(zip(m.sym.qd, qd)), **dict(zip(m.sym.qdd, qdd))})

    @cached_property
    def Y_y(self) -> sp.Matrix:
        """Y_y(q, v, a) theta = H_y a + C_y(q, v) v + D_y v + g_y = R J^-T Y(q, q'_v, q''_a)."""
        return self._left * self._Y_at(self.joint_rate(self.v), self.joint_accel(self.v, self.a))

    @cached_property
    def Y_P(self) -> sp.Matrix:
        """Y_P(q, v) theta = H_y v (image-space momentum): R J^-T [Y(q,0,a_v) - Y(q,0,0)]."""
        n = self.model.n
        zero = sp.zeros(n, 1)
        a_v = self.Jinv * self.R * self.v / self.alpha_l
        return self._left * (self._Y_at(zero, a_v) - self._Y_at(zero, zero))

    @cached_property
    def Y_N(self) -> sp.Matrix:
        """Y_N(q, v) theta = (C_y(q, v) - H_y'(q, v)) v + D_y v + g_y, so that
        F = d/dt(H_y y') + Y_N theta; H_y' v = (sum_i dY_P/dq_i q'_i) theta, v held."""
        m = self.model
        qd = self.joint_rate(self.v)
        Y0 = self.Y_y.xreplace(dict.fromkeys(self.a, 0))  # C_y v + D_y v + g_y
        dYP = sum((self.Y_P.diff(qi) * qdi for qi, qdi in zip(m.sym.q, qd)), sp.zeros(*self.Y_P.shape))
        return Y0 - dYP
