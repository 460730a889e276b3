"""Small robot descriptions that several test modules share (TOML text)."""

# Two-link planar arm, every field given.
PLANAR_2 = """\
name = "arm"
kind = "planar"
[[links]]
length = 0.3
m = 1.0
cx = 0.1
Izz = 0.01
[[links]]
length = 0.2
m = 0.5
cx = 0.05
Izz = 0.005
"""

# Three-link spatial DH arm with a prismatic second joint; format with name and
# convention ("standard" or "modified").
DH_PRISMATIC = """\
name = "{name}"
kind = "spatial"
convention = "{convention}"
[[links]]
a = 0.1
alpha = -1.5707963267948966
d = 0.4
offset = 0.3
m = 5.0
cx = 0.01
cy = -0.05
cz = 0.02
Ixx = 0.1
Ixy = 0.004
Iyy = 0.12
Izz = 0.05
fv = 0.4
[[links]]
joint = "prismatic"
a = 0.05
alpha = 1.5707963267948966
theta = 0.5
offset = 0.2
m = 2.0
cx = 0.02
cz = -0.1
Ixx = 0.05
Iyy = 0.06
Iyz = -0.002
Izz = 0.01
fv = 1.5
[[links]]
a = 0.3
alpha = 0.7
d = 0.05
m = 1.0
cx = -0.1
Ixx = 0.003
Iyy = 0.02
Izz = 0.02
"""

# Two-link planar arm whose second joint is a slider along the first link's direction.
PLANAR_SLIDER = """\
name = "slider2"
kind = "planar"
[[links]]
length = 0.4
m = 3.0
cx = 0.2
Izz = 0.05
fv = 0.3
[[links]]
joint = "prismatic"
length = 0.3
m = 1.2
cx = 0.1
cy = 0.02
Izz = 0.01
fv = 2.0
"""
