# motion_passages: bench-motion's own world. A 6 x 4 m room split by an inner wall at
# x = 3 whose only opening is a passage 0.43 m wide (the 0.33 m robot plus 10 cm,
# issue 5), and a closed pen of four low walls in the west half whose floor no path
# reaches (a goal there is unreachable).
version: 1
name: motion_passages
room:
  outline: [[0, 0], [6, 0], [6, 4], [0, 4]]
obstacles:
  - shape: box            # inner wall, south of the passage: y 0 .. 1.2
    center: [3.0, 0.6]
    size: [0.1, 1.2, 0.45]
  - shape: box            # inner wall, north of the passage: y 1.63 .. 4
    center: [3.0, 2.815]
    size: [0.1, 2.37, 0.45]
  - shape: box            # the pen: 1.0 x 1.0 m outside, 0.8 x 0.8 m of floor inside
    center: [1.7, 2.45]
    size: [1.0, 0.1, 0.45]
  - shape: box
    center: [1.7, 3.35]
    size: [1.0, 0.1, 0.45]
  - shape: box
    center: [1.25, 2.9]
    size: [0.1, 0.8, 0.45]
  - shape: box
    center: [2.15, 2.9]
    size: [0.1, 0.8, 0.45]
  - shape: cylinder       # a bin in the east half
    center: [4.6, 2.4]
    radius: 0.15
    height: 0.4
dock:
  pose: [0.3, 1.0, 0.0]
