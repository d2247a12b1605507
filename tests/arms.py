"""Small arms in the CAD parameter format, shared by the tests (mm, g, deg)."""

# A two-link revolute-revolute arm in the seed arm's layout (gravity -y, joints about z), rated motors.
RR = """
name = "rr"
ground = "base"
gravity = [0, -9.81, 0]
[units]
length = "mm"
mass = "g"
angle = "deg"
[[part]]
name = "base"
mass = 500
inertia = [1e5, 1e5, 1e5]
[[part]]
name = "link1"
mass = 300
com = [250, 0, 0]
inertia = [1e4, 6e6, 6e6]
[[part]]
name = "link2"
mass = 200
com = [200, 0, 0]
inertia = [1e4, 3e6, 3e6]
[[joint]]
name = "j1"
type = "revolute"
parent = "base"
child = "link1"
axis = [0, 0, 1]
lower = 0
upper = 180
[[joint]]
name = "j2"
type = "revolute"
parent = "link1"
child = "link2"
translation = [500, 0, 0]
axis = [0, 0, 1]
lower = -90
upper = 90
[[motor]]
name = "m1"
joint = "j1"
rating = 1e5
[[motor]]
name = "m2"
joint = "j2"
rating = 1e5
"""


# A prismatic-revolute arm (slider along x, then a hinge about z).
PR = """
name = "pr"
ground = "base"
gravity = [0, -9.81, 0]
[units]
length = "mm"
mass = "g"
[[part]]
name = "base"
mass = 500
inertia = [1e5, 1e5, 1e5]
[[part]]
name = "slider"
mass = 300
com = [0, 0, 0]
inertia = [1e5, 1e5, 1e5]
[[part]]
name = "arm"
mass = 200
com = [200, 0, 0]
inertia = [1e4, 3e6, 3e6]
[[joint]]
name = "slide"
type = "prismatic"
parent = "base"
child = "slider"
axis = [1, 0, 0]
lower = -500
upper = 500
[[joint]]
name = "hinge"
type = "revolute"
parent = "slider"
child = "arm"
axis = [0, 0, 1]
"""


def rated_rr(*, gear1: float = 1, rating1: float = 1e5, rating2: float = 1e5, name: str = "rr") -> str:
    """`RR` with other motor gears and ratings (N*mm)."""
    text = RR.replace('name = "rr"', f'name = "{name}"', 1)
    head, m1, m2 = text.split("[[motor]]")
    m1 = m1.replace("rating = 1e5", f"gear = {gear1}\nrating = {rating1}")
    m2 = m2.replace("rating = 1e5", f"rating = {rating2}")
    return "[[motor]]".join([head, m1, m2])
