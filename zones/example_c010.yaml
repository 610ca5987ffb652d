# Example camera file (SPEC section 6). Copy it to zones/<camera_id>.yaml and edit; `traffic-job zones validate`
# checks it. Coordinates are pixels of frame_size and are rescaled when a video's size differs.
camera: c010
frame_size: [1920, 1080]          # the coordinates below refer to this size
anchor: bottom_center             # the point of a box that crosses lines and enters zones
lines:
  - id: main_road
    points: [[80, 620], [1250, 560], [1900, 600]]   # a polyline
    directions: [southbound, northbound]  # names for crossing from its left side to its right side, and back:
                                          # "left" as seen on the image when walking from the first point to
                                          # the last, so for a line drawn left to right across the screen the
                                          # upper side is its left and the first name means moving down
    classes: [car, bus, truck, van]     # optional filter
polygons:
  - id: car_park
    points: [[1200, 700], [1900, 700], [1900, 1080], [1200, 1080]]
    roles: [dwell, origin, destination]
