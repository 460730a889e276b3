"""Standard (barycentric) parameters, the pseudo-inertia and the linear base-parameter map.

What ``pi`` means here: the model's physical vector ``pi`` holds, per link, the mass
``m``, the centre of mass ``c = (cx, cy, cz)`` and the inertia tensor *about the centre
of mass* ``I_c`` (``Ixx..Izz``), all in the link's (inertial) frame, then ``fv`` and
``fc`` (docs/model-api.md, :mod:`servogen.robots.chain`). The dynamics are *not* linear
in ``pi`` (``MX = m cx``, ``XX = Ixx + m (cy^2 + cz^2)``); they are linear in the
standard parameters ``phi`` per link::

    spatial: M, MX, MY, MZ, XX, XY, XZ, YY, YZ, ZZ, FV     (11 per link)
    planar:  M, MX, MY, ZZ, FV                              (5 per link)

with ``M = m``, ``h = (MX, MY, MZ) = m c`` and the inertia about the frame origin
``I_O = I_c + m (|c|^2 1 - c c^T)`` (parallel axes; ``XX = I_O[0, 0]``, ``XY =
I_O[0, 1]`` ...). The base parameters are then ``theta = B phi`` with a constant matrix
``B``: :func:`standard_layout` obtains it as the Jacobian of the model's
``base_parameters(pi(phi))`` (CasADi, exact) and checks that it is constant.

Physical consistency (Wensing, Kim and Slotine 2017): a link's parameters belong to a
rigid body with non-negative density iff its pseudo-inertia

    J = [[Sigma, h], [h^T, m]],   Sigma = tr(I_O)/2 * 1 - I_O   (second moments)

is positive semidefinite (``J`` is the mass-weighted second moment of ``(x, y, z, 1)``;
it implies ``m >= 0``, ``I_c >= 0`` and the triangle inequalities). For a planar link
only ``ZZ`` of ``Sigma`` is identifiable (``ZZ = Sigma_xx + Sigma_yy``); such a body
exists iff the 3x3 matrix

    J = [[ZZ, MX, MY], [MX, M, 0], [MY, 0, M]]

is positive semidefinite (``m >= 0`` and ``m ZZ >= MX^2 + MY^2``, i.e. ``Izz_c >= 0``).

Structural zeros of the description fix the matching standard parameters at 0 (``cx``
-> ``MX``, ``Ixy`` -> ``XY`` when ``cx`` or ``cy`` is also a zero, ``fv`` -> ``FV``, ...).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import IdentificationError

if TYPE_CHECKING:
    from servogen.model.loader import Model

SPATIAL_PHI = ("M", "MX", "MY", "MZ", "XX", "XY", "XZ", "YY", "YZ", "ZZ", "FV")
PLANAR_PHI = ("M", "MX", "MY", "ZZ", "FV")
_ZERO_TO_PHI = {"cx": "MX", "cy": "MY", "cz": "MZ", "fv": "FV"}
_PRODUCT_ZEROS = {"Ixy": ("XY", "cx", "cy"), "Ixz": ("XZ", "cx", "cz"), "Iyz": ("YZ", "cy", "cz")}
TINY_MASS = 1e-9   # relative to the largest mass: below it a link is massless (c = 0)


def _link_zeros(model) -> list[tuple[str, ...]]:
    desc = model.manifest.get("description", {})
    if "chain" in desc:
        return [tuple(j.get("zeros", ())) for j in desc["chain"]["joints"]]
    return [tuple(L.get("zeros", ())) for L in desc.get("links", ())]


def pi_fields(model: Model) -> tuple[str, ...]:
    """The per-link field names of ``pi`` (``("m", "cx", ..., "fc")``).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.

    Returns
    -------
    tuple of str
        The fields.
    """
    per = model.n_pi // model.n
    names = model.pi_names[:per]
    return tuple(nm[:-1] if nm.endswith("1") else nm for nm in names)


@dataclass(frozen=True)
class StandardLayout:
    """The standard-parameter layout of a model and its linear map to ``theta``.

    Attributes
    ----------
    planar : bool
        A planar arm's layout (else spatial).
    n : int
        Number of links.
    kinds : tuple of str
        Per-link parameter kinds (:data:`SPATIAL_PHI` or :data:`PLANAR_PHI`).
    names : tuple of str
        ``("M1", "MX1", ..., "FV1", "M2", ...)``.
    fixed : ndarray of bool
        Standard parameters that are structural zeros.
    B : ndarray, shape (n_theta, n_phi)
        ``theta = B phi``.
    fields : tuple of str
        Per-link fields of ``pi``.
    """

    planar: bool
    n: int
    kinds: tuple[str, ...]
    names: tuple[str, ...]
    fixed: np.ndarray
    B: np.ndarray
    fields: tuple[str, ...]

    @property
    def per(self) -> int:
        return len(self.kinds)

    @property
    def n_phi(self) -> int:
        return self.n * self.per

    def index(self, kind: str, link: int) -> int:
        """Index in ``phi`` of parameter ``kind`` (``"M"``, ``"XX"``...) of ``link`` (0-based).

        Parameters
        ----------
        kind : str
            The parameter's kind.
        link : int
            The link (0-based).

        Returns
        -------
        int
            The index.
        """
        return link * self.per + self.kinds.index(kind)

    def indices(self, kind: str) -> np.ndarray:
        """The indices in ``phi`` of parameter ``kind`` of every link.

        Parameters
        ----------
        kind : str
            The parameter's kind (``"M"``, ``"XX"``...).

        Returns
        -------
        numpy.ndarray
            ``n`` indices.
        """
        return np.array([self.index(kind, i) for i in range(self.n)])


# ---- pi <-> phi (NumPy) ---------------------------------------------------------------------

def _inertia_O(kinds, p) -> np.ndarray | None:
    g = dict(zip(kinds, p))
    if "XX" not in g:
        return None
    return np.array([[g["XX"], g["XY"], g["XZ"]], [g["XY"], g["YY"], g["YZ"]], [g["XZ"], g["YZ"], g["ZZ"]]])


def phi_of_pi(layout: StandardLayout, pi: ArrayLike) -> np.ndarray:
    """Standard parameters of a physical vector ``pi`` (the model's layout).

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.
    pi : array_like
        The physical vector.

    Returns
    -------
    numpy.ndarray
        ``phi``.
    """
    pi = np.asarray(pi, float).reshape(layout.n, -1)
    out = np.zeros((layout.n, layout.per))
    for i in range(layout.n):
        f = dict(zip(layout.fields, pi[i]))
        m = f["m"]
        c = np.array([f.get("cx", 0.0), f.get("cy", 0.0), f.get("cz", 0.0)])
        if layout.planar:
            ZZ = f["Izz"] + m * (c[0] ** 2 + c[1] ** 2)
            out[i] = [m, m * c[0], m * c[1], ZZ, f.get("fv", 0.0)]
        else:
            Ic = np.array([[f["Ixx"], f["Ixy"], f["Ixz"]], [f["Ixy"], f["Iyy"], f["Iyz"]],
                           [f["Ixz"], f["Iyz"], f["Izz"]]])
            IO = Ic + m * ((c @ c) * np.eye(3) - np.outer(c, c))
            out[i] = [m, *(m * c), IO[0, 0], IO[0, 1], IO[0, 2], IO[1, 1], IO[1, 2], IO[2, 2],
                      f.get("fv", 0.0)]
    phi = out.reshape(-1)
    phi[layout.fixed] = 0.0
    return phi


def pi_of_phi(layout: StandardLayout, phi: ArrayLike, fc: ArrayLike | None = None,
              tiny_mass: float = TINY_MASS) -> np.ndarray:
    """The physical vector ``pi`` (COM, inertia about the COM) of standard parameters.

    A link whose mass is below ``tiny_mass`` times the largest is massless: ``c = 0`` and
    ``I_c = I_O`` (its first moments vanish with its mass in a consistent solution).
    ``fc`` gives the Coulomb coefficients (default 0).

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.
    phi : array_like
        Standard parameters.
    fc : array_like, optional
        Coulomb coefficients.
    tiny_mass : float
        The relative mass below which a link is massless.

    Returns
    -------
    numpy.ndarray
        ``pi``.
    """
    P = np.asarray(phi, float).reshape(layout.n, layout.per)
    mmax = max(float(np.max(np.abs(P[:, 0]))), 1e-300)
    fcv = np.zeros(layout.n) if fc is None else np.asarray(fc, float)
    rows = []
    for i in range(layout.n):
        g = dict(zip(layout.kinds, P[i]))
        m = g["M"]
        h = np.array([g["MX"], g["MY"], g.get("MZ", 0.0)])
        massless = abs(m) <= tiny_mass * mmax
        c = np.zeros(3) if massless else h / m
        vals = {"m": m, "cx": c[0], "cy": c[1], "cz": c[2], "fv": g["FV"], "fc": fcv[i]}
        if layout.planar:
            vals["Izz"] = g["ZZ"] - (0.0 if massless else (h[0] ** 2 + h[1] ** 2) / m)
        else:
            IO = _inertia_O(layout.kinds, P[i])
            assert IO is not None  # a spatial layout has the inertia kinds
            Ic = IO - (0.0 if massless else ((h @ h) * np.eye(3) - np.outer(h, h)) / m)
            vals.update(Ixx=Ic[0, 0], Ixy=Ic[0, 1], Ixz=Ic[0, 2], Iyy=Ic[1, 1], Iyz=Ic[1, 2], Izz=Ic[2, 2])
        rows.append([vals.get(k, 0.0) for k in layout.fields])
    return np.array(rows).reshape(-1)


# ---- pseudo-inertia ---------------------------------------------------------------------------

def pseudo_inertia_map(layout: StandardLayout) -> np.ndarray:
    """The constant linear map ``vec(J_i) = P[i] @ phi``: shape ``(n, d*d, n_phi)``,
    ``d = 4`` (spatial) or ``3`` (planar), ``vec`` row-major.

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.

    Returns
    -------
    numpy.ndarray
        ``P``.
    """
    d = 3 if layout.planar else 4
    P = np.zeros((layout.n, d * d, layout.n_phi))

    def put(i, r, c, kind, coef=1.0):
        j = layout.index(kind, i)
        P[i, r * d + c, j] += coef
        if r != c:
            P[i, c * d + r, j] += coef

    for i in range(layout.n):
        if layout.planar:
            put(i, 0, 0, "ZZ")
            put(i, 0, 1, "MX")
            put(i, 0, 2, "MY")
            put(i, 1, 1, "M")
            put(i, 2, 2, "M")
        else:
            # Sigma = tr(I_O)/2 - I_O: Sigma_xx = (YY + ZZ - XX)/2, Sigma_xy = -XY, ...
            for r, (a, b, cc) in enumerate((("YY", "ZZ", "XX"), ("XX", "ZZ", "YY"), ("XX", "YY", "ZZ"))):
                put(i, r, r, a, 0.5)
                put(i, r, r, b, 0.5)
                put(i, r, r, cc, -0.5)
            put(i, 0, 1, "XY", -1.0)
            put(i, 0, 2, "XZ", -1.0)
            put(i, 1, 2, "YZ", -1.0)
            put(i, 0, 3, "MX")
            put(i, 1, 3, "MY")
            put(i, 2, 3, "MZ")
            put(i, 3, 3, "M")
    return P


def pseudo_inertias(layout: StandardLayout, phi: ArrayLike) -> np.ndarray:
    """Every link's pseudo-inertia: shape ``(n, d, d)``.

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.
    phi : array_like
        Standard parameters.

    Returns
    -------
    numpy.ndarray
        ``(n, d, d)``.
    """
    P = pseudo_inertia_map(layout)
    d = 3 if layout.planar else 4
    return (P @ np.asarray(phi, float)).reshape(layout.n, d, d)


def pseudo_inertia_eigenvalues(layout: StandardLayout, phi: ArrayLike) -> np.ndarray:
    """Eigenvalues of every link's pseudo-inertia, ascending: shape ``(n, d)``.

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.
    phi : array_like
        Standard parameters.

    Returns
    -------
    numpy.ndarray
        ``(n, d)``.
    """
    return np.linalg.eigvalsh(pseudo_inertias(layout, phi))


def project_consistent(layout: StandardLayout, phi: ArrayLike) -> np.ndarray:
    """The nearest standard parameters whose pseudo-inertias are positive semidefinite
    (eigenvalues clipped at 0; planar links: ``m >= 0``, ``m ZZ >= |h|^2``), friction
    ``FV >= 0``. Used to remove a solver's tolerance-level violations.

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.
    phi : array_like
        Standard parameters.

    Returns
    -------
    numpy.ndarray
        The projected ``phi``.
    """
    P = np.asarray(phi, float).reshape(layout.n, layout.per).copy()
    for i in range(layout.n):
        g = dict(zip(layout.kinds, P[i]))
        if layout.planar:
            m = max(g["M"], 0.0)
            h2 = g["MX"] ** 2 + g["MY"] ** 2
            if m == 0.0:
                g.update(M=0.0, MX=0.0, MY=0.0, ZZ=max(g["ZZ"], 0.0))
            else:
                g.update(M=m, ZZ=max(g["ZZ"], h2 / m))
        else:
            J = pseudo_inertias(layout, P.reshape(-1))[i]
            w, V = np.linalg.eigh(J)
            if w.min() < 0:
                J = (V * np.maximum(w, 0.0)) @ V.T
                S = J[:3, :3]
                IO = np.trace(S) * np.eye(3) - S
                g.update(M=J[3, 3], MX=J[0, 3], MY=J[1, 3], MZ=J[2, 3], XX=IO[0, 0], XY=IO[0, 1],
                         XZ=IO[0, 2], YY=IO[1, 1], YZ=IO[1, 2], ZZ=IO[2, 2])
        g["FV"] = max(g["FV"], 0.0)
        P[i] = [g[k] for k in layout.kinds]
    out = P.reshape(-1)
    out[layout.fixed] = 0.0
    return out


# ---- rotors ------------------------------------------------------------------------------------

def _rpy_matrix(rpy) -> np.ndarray:
    """URDF's ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp_, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp_, 0, sp], [0, 1, 0], [-sp, 0, cp_]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def joint_axes(model: Model) -> tuple[np.ndarray, tuple[str, ...]]:
    """Each joint's axis in its link's inertial frame (the frame of ``pi``), shape ``(n, 3)``
    (unit vectors), and the joint types: from the model's description, through its chain.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.

    Returns
    -------
    tuple
        ``(axes, types)``.
    """
    from servogen.robots import from_dict
    from servogen.robots.chain import Chain
    from servogen.robots.description import chain_from_description

    desc = from_dict(model.manifest["description"], origin=f"{getattr(model, 'path', model.name)}/manifest.json")
    chain = desc if isinstance(desc, Chain) else chain_from_description(desc)
    out = np.zeros((model.n, 3))
    for i, j in enumerate(chain.joints):
        R = np.eye(3)
        for o in j.inertial.frame:
            R = R @ _rpy_matrix(o.rpy)
        a = R.T @ np.asarray(j.axis, float)
        out[i] = a / np.linalg.norm(a)
    return out, tuple(j.type for j in chain.joints)


def rotor_map(model: Model, layout: StandardLayout) -> np.ndarray:
    """``U``, shape ``(n_phi, n)``: column ``i`` the standard parameters of a rotor of unit
    inertia turning about revolute joint ``i``'s axis ``a`` with its link: ``I_O += a a^T``
    (kinetic energy ``Ir (a . omega)^2 / 2``; how a description carries a motor's reflected
    inertia ``Jm G^2``, e.g. ``puma560_motors``). Zero for a prismatic joint. No rigid
    body has such an inertia (it breaks the triangle inequality); the SDP's
    ``rotor=True`` allows ``Ir_i >= 0`` on top of each consistent link.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    layout : StandardLayout
        The standard-parameter layout.

    Returns
    -------
    numpy.ndarray
        ``U``.
    """
    U = np.zeros((layout.n_phi, model.n))
    axes, types = joint_axes(model)
    for i, typ in enumerate(types):
        if typ != "revolute":
            continue
        a = axes[i]
        if layout.planar:
            U[layout.index("ZZ", i), i] = 1.0
            continue
        for (r, c), k in {(0, 0): "XX", (0, 1): "XY", (0, 2): "XZ", (1, 1): "YY", (1, 2): "YZ",
                          (2, 2): "ZZ"}.items():
            U[layout.index(k, i), i] = a[r] * a[c]
    U[layout.fixed] = 0.0
    return U


# ---- the layout and B --------------------------------------------------------------------------

def _fixed_mask(model, planar, kinds) -> np.ndarray:
    zeros = _link_zeros(model)
    fixed = np.zeros((model.n, len(kinds)), bool)
    for i in range(model.n):
        z = set(zeros[i]) if i < len(zeros) else set()
        for f, k in _ZERO_TO_PHI.items():
            if f in z and k in kinds:
                fixed[i, kinds.index(k)] = True
        for f, (k, ca_, cb) in _PRODUCT_ZEROS.items():
            if f in z and k in kinds:
                if ca_ in z or cb in z:
                    fixed[i, kinds.index(k)] = True
                else:
                    raise IdentificationError(
                        f"link {i + 1}: {f} is a structural zero while {ca_} and {cb} are not; the "
                        f"standard parameter {k}{i + 1} = {f} - m {ca_} {cb} is then not linear in the "
                        "identified parameters: remove it from 'zeros' (or make the COM component zero)")
    return fixed.reshape(-1)


def standard_layout(model: Model) -> StandardLayout:
    """The standard-parameter layout of ``model`` and ``B`` with ``theta = B phi``.

    ``B`` is the Jacobian of ``base_parameters(pi_of_phi(phi))`` (CasADi SX), evaluated at
    two generic points; they must agree (the map is linear) or an
    :class:`~servogen.errors.IdentificationError` says why.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.

    Returns
    -------
    StandardLayout
        The layout, with ``B``.
    """
    fields = pi_fields(model)
    planar = "cz" not in fields
    kinds = PLANAR_PHI if planar else SPATIAL_PHI
    n, per = model.n, len(kinds)
    fixed = _fixed_mask(model, planar, kinds)
    phi = ca.SX.sym("phi", n * per)
    pis = []
    for i in range(n):
        g = {k: (ca.SX(0) if fixed[i * per + j] else phi[i * per + j]) for j, k in enumerate(kinds)}
        m = g["M"]
        h = [g["MX"], g["MY"], g.get("MZ", ca.SX(0))]
        c = [hk / m for hk in h]
        vals = {"m": m, "cx": c[0], "cy": c[1], "cz": c[2], "fv": g["FV"], "fc": ca.SX(0)}
        hh = h[0] ** 2 + h[1] ** 2 + h[2] ** 2
        if planar:
            vals["Izz"] = g["ZZ"] - (h[0] ** 2 + h[1] ** 2) / m
        else:
            IO = [[g["XX"], g["XY"], g["XZ"]], [g["XY"], g["YY"], g["YZ"]], [g["XZ"], g["YZ"], g["ZZ"]]]
            Ic = [[IO[r][s] - ((hh if r == s else 0) - h[r] * h[s]) / m for s in range(3)] for r in range(3)]
            vals.update(Ixx=Ic[0][0], Ixy=Ic[0][1], Ixz=Ic[0][2], Iyy=Ic[1][1], Iyz=Ic[1][2], Izz=Ic[2][2])
        pis += [vals.get(k, ca.SX(0)) for k in fields]
    theta = model.casadi("base_parameters")(ca.vertcat(*pis))
    jac = ca.Function("B", [phi], [ca.densify(ca.jacobian(theta, phi))])
    rng = np.random.default_rng(12345)

    def point():
        x = rng.uniform(-0.5, 0.5, n * per)
        x[np.arange(n) * per] = rng.uniform(1.0, 2.0, n)
        return x

    B1, B2 = (np.array(jac(point())) for _ in range(2))
    scale = max(np.abs(B1).max(), 1.0)
    if np.abs(B1 - B2).max() > 1e-9 * scale:
        raise IdentificationError(
            f"{model.name}: the base parameters are not linear in the standard parameters "
            "(a structural zero that the standard layout cannot express?)")
    B1[:, fixed] = 0.0
    B1[np.abs(B1) < 1e-14 * scale] = 0.0
    names = tuple(f"{k}{i}" for i in range(1, n + 1) for k in kinds)
    return StandardLayout(planar, n, kinds, names, fixed, B1, fields)


# ---- descriptions ------------------------------------------------------------------------------

def clean_for_description(layout: StandardLayout, pi: ArrayLike) -> np.ndarray:
    """``pi`` with tolerance-level violations of the description's ranges removed:
    masses, ``fv`` and ``fc`` clipped at 0, the inertia about the COM made positive
    semidefinite (eigenvalues clipped at 0; planar ``Izz`` at a tiny positive value).

    Parameters
    ----------
    layout : StandardLayout
        The standard-parameter layout.
    pi : array_like
        The physical vector.

    Returns
    -------
    numpy.ndarray
        The cleaned ``pi``.
    """
    P = np.asarray(pi, float).reshape(layout.n, -1).copy()
    F = {k: j for j, k in enumerate(layout.fields)}
    for i in range(layout.n):
        for k in ("m", "fv", "fc"):
            if k in F:
                P[i, F[k]] = max(P[i, F[k]], 0.0)
        if layout.planar:
            P[i, F["Izz"]] = max(P[i, F["Izz"]], 1e-12)
        else:
            Ic = np.array([[P[i, F["Ixx"]], P[i, F["Ixy"]], P[i, F["Ixz"]]],
                           [P[i, F["Ixy"]], P[i, F["Iyy"]], P[i, F["Iyz"]]],
                           [P[i, F["Ixz"]], P[i, F["Iyz"]], P[i, F["Izz"]]]])
            w, V = np.linalg.eigh(Ic)
            if w.min() < 0:
                Ic = (V * np.maximum(w, 0.0)) @ V.T
                for k, (r, s) in {"Ixx": (0, 0), "Ixy": (0, 1), "Ixz": (0, 2), "Iyy": (1, 1),
                                  "Iyz": (1, 2), "Izz": (2, 2)}.items():
                    P[i, F[k]] = Ic[r, s]
    return P.reshape(-1)


def description_with_pi(model: Model, pi: ArrayLike, name: str,
                        source: str = "") -> dict[str, Any]:
    """The model's robot description (its manifest's, the TOML layout) with the inertial
    parameters and friction of ``pi``, renamed ``name``. Structural zeros stay zeros.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model (its manifest's description).
    pi : array_like
        The physical vector.
    name : str
        The new robot's name.
    source : str
        Where the parameters came from (a comment of the description).

    Returns
    -------
    dict
        The description's tables.
    """
    desc = copy.deepcopy(model.manifest["description"])
    P = np.asarray(pi, float).reshape(model.n, -1)
    fields = pi_fields(model)

    def val(i, k):
        v = float(P[i, fields.index(k)]) if k in fields else 0.0
        return 0.0 if v == 0.0 else v   # no -0.0

    if "chain" in desc:
        ch = desc["chain"]
        ch["name"] = name
        if source:
            ch["source"] = source
        for i, j in enumerate(ch["joints"]):
            zeros = set(j.get("zeros", ()))
            z = lambda k: 0.0 if k in zeros else val(i, k)   # noqa: E731, B023 -- used here
            j["inertial"]["m"] = val(i, "m")
            j["inertial"]["com"] = [z("cx"), z("cy"), z("cz")]
            j["inertial"]["inertia"] = [z(k) for k in ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")]
            j["fv"], j["fc"] = z("fv"), val(i, "fc")
        return desc
    desc["name"] = name
    if source:
        desc["source"] = source
    for i, L in enumerate(desc["links"]):
        zeros = set(L.get("zeros", ()))
        for k in fields:
            L[k] = 0.0 if k in zeros else val(i, k)
    return desc
