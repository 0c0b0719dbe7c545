# living_room: robovac's default world. A 5 x 4 m room (20 m^2, the seed's
# specified size) with a doorway to a hall, a stairwell drop in one corner, a table
# on four legs, a sofa against the north wall, a bin, a rug and three dirt patches of
# the seed's three levels (teaspoon, tablespoon, three tablespoons).
version: 1
name: living_room
room:
  outline: [[0, 0], [5, 0], [5, 4], [0, 4]]
  wall_height: 0.5
  wall_thickness: 0.1
  doorways:
    - from: [5.0, 1.5]
      to: [5.0, 2.4]
      outside_depth: 1.5
holes:
  - polygon: [[4.2, 3.2], [4.9, 3.2], [4.9, 3.9], [4.2, 3.9]]
    depth: 0.3
obstacles:
  - shape: box            # table top, high above the robot
    center: [2.5, 0.5]
    size: [1.0, 0.6, 0.03]
    z_min: 0.7
  - shape: cylinder       # its legs
    center: [2.05, 0.25]
    radius: 0.025
    height: 0.7
  - shape: cylinder
    center: [2.95, 0.25]
    radius: 0.025
    height: 0.7
  - shape: cylinder
    center: [2.05, 0.75]
    radius: 0.025
    height: 0.7
  - shape: cylinder
    center: [2.95, 0.75]
    radius: 0.025
    height: 0.7
  - shape: box            # sofa against the north wall
    center: [2.5, 3.7]
    size: [1.2, 0.5, 0.45]
  - shape: cylinder       # bin
    center: [4.6, 0.4]
    radius: 0.15
    height: 0.4
bumps:
  - polygon: [[1.0, 1.0], [2.0, 1.0], [2.0, 1.8], [1.0, 1.8]]
    height: 0.008
dirt:
  - polygon: [[1.6, 2.6], [1.9, 2.6], [1.9, 2.9], [1.6, 2.9]]
    grains: 30
  - polygon: [[3.3, 2.0], [3.6, 2.0], [3.6, 2.3], [3.3, 2.3]]
    grains: 100
  - polygon: [[2.2, 1.4], [2.5, 1.4], [2.5, 1.7], [2.2, 1.7]]
    grains: 300
dock:
  pose: [0.3, 2.0, 0.0]
