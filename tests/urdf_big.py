"""``big_urdf(N, M, size)``: a URDF of ``N`` links, a chain of ``M`` revolute joints from
``base`` to ``c<M>``, the other links hung below ``c<M>`` by fixed joints (one deep fixed
tree), padded with a comment to ``size`` characters. ``python urdf_big.py N M SIZE FILE``
writes one (the measurement of docs/robustness.md)."""

import sys


def big_urdf(N, M, PAD=0):
    out = ['<?xml version="1.0"?>', '<robot name="big">']
    inert = ('<inertial><origin xyz="0.01 0.02 0.03" rpy="0 0 0"/><mass value="1.0"/>'
             '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>')
    out.append('<link name="base"/>')
    for i in range(1, M + 1):
        out.append(f'<link name="c{i}">{inert}</link>')
        ax = ["0 0 1", "0 1 0", "1 0 0"][i % 3]
        out.append(f'<joint name="j{i}" type="revolute"><parent link="{"base" if i == 1 else f"c{i-1}"}"/><child link="c{i}"/>'
                   f'<origin xyz="0.1 0.02 0.05" rpy="0.1 0.2 0.3"/><axis xyz="{ax}"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    # the rest: a deep tree of fixed links under the last chain link
    prev = f"c{M}"
    for k in range(N - M - 1):
        out.append(f'<link name="f{k}">{inert}</link>')
        out.append(f'<joint name="fj{k}" type="fixed"><parent link="{prev}"/><child link="f{k}"/><origin xyz="0.001 0 0" rpy="0 0 0.01"/></joint>')
        prev = f"f{k}"
    out.append('</robot>')
    text = "\n".join(out)
    pad = PAD - len(text) - 20
    if pad > 0:
        text = text.replace('</robot>', '<!--' + 'x' * pad + '--></robot>')
    return text


if __name__ == "__main__":
    t = big_urdf(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
    open(sys.argv[4], "w").write(t)
    print(len(t))
