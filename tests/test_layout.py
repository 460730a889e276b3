"""servogen.layout.Layout: one declaration gives sizes, slices, pack/unpack, the CasADi
split/join and the C rows, consistently."""

import casadi as ca
import numpy as np
import pytest

from servogen.control.state import ControllerState, state_layout
from servogen.layout import Block, Layout


def test_pack_unpack_round_trip_column_major():
    L = Layout.of(("a", (2,)), ("M", (2, 3), "a matrix"), ("s", ()))
    rng = np.random.default_rng(0)
    vals = {"a": rng.normal(size=2), "M": rng.normal(size=(2, 3)), "s": 1.5}
    x = L.pack(vals)
    assert x.shape == (9,) and L.size == 9
    np.testing.assert_array_equal(x[2:8], vals["M"].ravel(order="F"))
    back = L.unpack(x)
    assert back["s"] == 1.5 and back["M"].shape == (2, 3)
    np.testing.assert_array_equal(back["M"], vals["M"])


def test_split_and_join_agree_with_pack():
    L = Layout.of(("a", (2,)), ("M", (2, 3)), ("s", ()))
    x, parts = L.symbol("x")
    f = ca.Function("f", [x], [L.join({"s": parts["s"], "M": 2 * parts["M"], "a": parts["a"]})])
    v = np.arange(9.0)
    np.testing.assert_array_equal(np.ravel(f(v)), L.pack({**{k: w for k, w in L.unpack(v).items()},
                                                         "M": 2 * L.unpack(v)["M"]}))


def test_join_refuses_a_missing_or_wrong_sized_block():
    L = Layout.of(("a", (2,)), ("b", (3,)))
    with pytest.raises(KeyError, match="'b'"):
        L.join({"a": ca.SX.sym("a", 2)})
    with pytest.raises(ValueError, match="b has 2 values, the layout 3"):
        L.join({"a": ca.SX.sym("a", 2), "b": ca.SX.sym("b", 2)})


def test_duplicate_names_and_c_rows():
    with pytest.raises(ValueError, match="twice"):
        Layout.of(("a", ()), ("a", (2,)))
    L = Layout((Block("T", (), "sample time (s)"), Block("K", (2,), "gain")))
    assert L.c_rows() == ["double T;  /* sample time (s) */", "double K[2];  /* gain */"]


def test_controller_state_packs_in_the_law_layout():
    p = 4
    L = state_layout(p)
    x = np.arange(L.size, dtype=float)
    st = ControllerState.unpack(x, p)
    np.testing.assert_array_equal(st.pack(), x)
    assert st.Z.shape == (p, p) and isinstance(st.t0, float)
    assert L.names[-2:] == ("s0", "t0")
