"""What a control law declares: :class:`Law`, and the robot it needs: :class:`RobotNeeds`.

A law is one declared object (one module per law in this package, or in a user's own
package, found through the ``servogen.laws`` entry points: :mod:`servogen.control.laws`).
It says

- its name, its source (paper and equations) and a one-line description;
- what it measures (``"q"``, ``"qd"`` — only laws that may use joint velocities — and
  ``"y"``, image coordinates from a camera) and what kind of reference it follows
  (``"joint"``: ``q_d(t)``, or ``"image"``: ``y_d(t)``);
- which robots it accepts (:class:`RobotNeeds`), checked by :meth:`Law.check_robot` before
  anything is built: a mismatch is one line naming the law, the robot and the need;
- its parameters: a pydantic model of its gains with their ranges, and the layout
  (:class:`~servogen.layout.Layout`) of the run-time vector ``prm`` they pack into, so one
  compiled library serves every run of a law and robot;
- its state layout, and one graph builder ``step(t, m, x, prm) -> (tau, x_next, aux)``
  in CasADi (``m`` the measurement vector in the order of :meth:`Law.measurement_layout`).

Knows nothing of plants, simulation, sweeps or C files.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from pydantic import BaseModel

from servogen.errors import UnsupportedRobotError
from servogen.layout import Layout

if TYPE_CHECKING:
    from servogen.model.loader import Model


@dataclass(frozen=True)
class RobotNeeds:
    """The robots a law accepts.

    Attributes
    ----------
    n_joints : tuple of int, or None
        The numbers of joints accepted (None: any).
    planar : bool or None
        True: planar arms only; False: spatial only; None: either.
    joint_types : tuple of str
        The joint types accepted (``"revolute"``, ``"prismatic"``).
    """

    n_joints: tuple[int, ...] | None = None
    planar: bool | None = None
    joint_types: tuple[str, ...] = ("revolute", "prismatic")

    def text(self) -> str:
        """What the need is, in words (for messages and ``servogen list``).

        Returns
        -------
        str
            E.g. ``"a two-joint planar arm with revolute joints"``.
        """
        words = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven"}
        parts = []
        if self.n_joints is not None:
            parts.append(" or ".join(words.get(n, str(n)) for n in self.n_joints) + "-joint")
        else:
            parts.append("serial")
        if self.planar is True:
            parts.append("planar")
        elif self.planar is False:
            parts.append("spatial")
        parts.append("arm")
        if tuple(self.joint_types) != ("revolute", "prismatic"):
            parts.append(f"({'/'.join(self.joint_types)} joints)")
        return " ".join(parts)

    def problem(self, model: Model) -> str:
        """What ``model`` is, when the law does not accept it (else ``""``).

        Parameters
        ----------
        model : servogen.model.loader.Model
            The robot's model.

        Returns
        -------
        str
            What does not fit, or ``""``.
        """
        n = int(model.n)
        planar = bool(getattr(model, "planar", False))
        types = tuple(getattr(model, "joint_types", ()) or ("revolute",) * n)
        bad = sorted(set(types) - set(self.joint_types))
        if ((self.n_joints is not None and n not in self.n_joints)
                or (self.planar is True and not planar) or (self.planar is False and planar)):
            return f"is a {n}-joint {'planar' if planar else 'spatial'} arm"
        if bad:
            return f"has {'/'.join(bad)} joints"
        return ""


@dataclass(frozen=True)
class Law:
    """A control law, declared.

    Attributes
    ----------
    name : str
        The registry name (``law = "<name>"`` in a scenario).
    reference : str
        The source: authors, title, venue, and the equations implemented.
    description : str
        One line (``servogen list``).
    measures : tuple of str
        Subset of ``("q", "qd", "y")``, in the order of the measurement vector.
    reference_kind : str
        ``"joint"`` (``q_d, q_d', q_d''``) or ``"image"`` (``y_d, y_d', y_d''``).
    robots : RobotNeeds
        The robots the law accepts.
    params : type
        A pydantic model of the law's parameters (gains with ranges); its fields
        may be scalars (broadcast) or per-joint lists.
    param_layout : callable ``(model, params, reference) -> Layout``
        The layout of ``prm``, with its values from ``params`` and the reference's
        parameters (a joint reference's or a circle's: run-time values too).
    state_layout : callable ``(model, params) -> Layout``
        The layout of the law's state ``x``.
    build : callable ``(model, params, reference) -> casadi.Function``
        The graph ``step(t, m, x, prm) -> (tau, x_next, aux)``, ``prm`` symbolic (the
        values of ``params`` only fix what the graph's structure depends on).
    init_state : callable ``(model, params, reference, t0, m0) -> ndarray``
        The state at the first sample (``m0`` the first measurement).
    """

    name: str
    reference: str
    description: str
    measures: tuple[str, ...]
    reference_kind: str
    robots: RobotNeeds
    params: type[BaseModel]
    param_layout: Callable
    state_layout: Callable
    build: Callable
    init_state: Callable
    uses_velocity: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        bad = sorted(set(self.measures) - {"q", "qd", "y"})
        if bad or not self.measures:
            raise ValueError(f"law {self.name!r}: measures {self.measures!r}; use q, qd, y")
        if self.reference_kind not in ("joint", "image"):
            raise ValueError(f"law {self.name!r}: reference_kind {self.reference_kind!r}; "
                             "use 'joint' or 'image'")
        object.__setattr__(self, "uses_velocity", "qd" in self.measures)

    def check_robot(self, model: Model) -> None:
        """Raise :class:`~servogen.errors.UnsupportedRobotError` (one line: the law, the
        robot, what the law needs) unless the law accepts ``model``.

        Parameters
        ----------
        model : servogen.model.loader.Model
            The robot's model.
        """
        problem = self.robots.problem(model)
        if problem:
            raise UnsupportedRobotError(
                f"law {self.name!r} needs a {self.robots.text()}; robot "
                f"{getattr(model, 'name', '?')!r} {problem}: choose another law or robot")

    def measurement_layout(self, model: Model) -> Layout:
        """The measurement vector ``m``: ``q`` (n), ``qd`` (n), ``y`` (2), as measured.

        Parameters
        ----------
        model : servogen.model.loader.Model
            The robot's model.

        Returns
        -------
        servogen.layout.Layout
            The blocks of ``m``, in the order the law declares.
        """
        n = int(model.n)
        widths = {"q": (n,), "qd": (n,), "y": (2,)}
        return Layout.of(*((k, widths[k]) for k in self.measures))

    def parameters(self, model: Model | None, **values: Any) -> BaseModel:
        """The validated parameter model (``values`` override the defaults).

        Parameters
        ----------
        model : servogen.model.loader.Model or None
            The robot's model (None: checks that need no model, as a scenario's).
        **values
            Parameter name -> value.

        Returns
        -------
        pydantic.BaseModel
            The validated parameters.
        """
        return self.params.model_validate(values)

    def prm(self, model: Model, params: BaseModel, reference: object) -> np.ndarray:
        """The values of ``prm`` for ``params`` and ``reference``.

        Parameters
        ----------
        model : servogen.model.loader.Model
            The robot's model.
        params : pydantic.BaseModel
            The validated parameters.
        reference : object
            The reference.

        Returns
        -------
        numpy.ndarray
            ``prm``.
        """
        return self.param_layout(model, params, reference).defaults()

    def step_function(self, model: Model, params: BaseModel, reference: object) -> ca.Function:
        """The law's graph for ``model`` (checked first: :meth:`check_robot`).

        Parameters
        ----------
        model : servogen.model.loader.Model
            The robot's model.
        params : pydantic.BaseModel
            The validated parameters.
        reference : object
            The reference.

        Returns
        -------
        casadi.Function
            ``step(t, m, x, prm) -> (tau, x_next, aux)``.
        """
        self.check_robot(model)
        return self.build(model, params, reference)


def per_joint(value: float | Sequence[float], n: int, name: str) -> tuple[float, ...]:
    """A gain given as a scalar (every joint) or as ``n`` values, as ``n`` floats.

    Parameters
    ----------
    value : float or sequence of float
        One value, or one per joint.
    n : int
        The number of joints.
    name : str
        The gain's name, for the message.

    Returns
    -------
    tuple of float
        ``n`` values.
    """
    v = np.atleast_1d(np.asarray(value, float)).ravel()
    if v.size == 1:
        v = np.full(n, v[0])
    if v.size != n:
        from servogen.errors import GainsError

        raise GainsError(f"{name} has {v.size} values; give one or one per joint ({n})")
    return tuple(float(x) for x in v)
