# Camera file for ../shared/data/videos/saoyan_vehiclecounting/test.mp4 (elevated view of a divided freeway, 640x360,
# 984 frames): the count lines and zones of ../shared/data/counts/saoyan.yaml, plus a calibration for speeds.
# Copy the clip under a name that carries this camera id, e.g. saoyan_20261212T060000.mp4.
camera: saoyan
frame_size: [640, 360]
anchor: bottom_center
lines:
  - id: near_carriageway
    # horizontal line across the right-hand (near) carriageway, drawn left to right;
    # its left side is the upper side: first name = moving down (toward camera)
    points: [[85, 210], [585, 210]]
    directions: [toward_camera, away_from_camera]
  - id: far_carriageway
    # vertical line across the upper-left carriageway, drawn top to bottom;
    # its left side is screen-right: first name = moving left
    points: [[100, 15], [100, 125]]
    directions: [westbound, eastbound]
polygons:
  - id: near_entry
    points: [[60, 250], [620, 250], [640, 360], [20, 360]]
    roles: [origin]
  - id: near_exit
    points: [[240, 40], [420, 40], [470, 100], [200, 100]]
    roles: [destination]
  - id: near_section
    points: [[200, 100], [470, 100], [600, 250], [60, 250]]
    roles: [dwell]
calibration:
  # From the lane markings of the near carriageway (US freeway: 12 ft = 3.66 m lanes, broken lane lines of
  # 10 ft = 3.05 m dashes every 40 ft = 12.19 m). x: across the road, 0 on the leftmost broken line, one lane
  # (3.66 m) per line to the right; y: along the road away from the camera, 0 at the near end of the nearest
  # dash. Both ends of the nearest dash and of the next one on each of the four broken lines.
  points:
    - {image: [195, 220], ground: [0.0, 0.0]}
    - {image: [214, 181], ground: [0.0, 3.05]}
    - {image: [251, 113], ground: [0.0, 12.19]}
    - {image: [258, 99], ground: [0.0, 15.24]}
    - {image: [296, 220], ground: [3.66, 0.0]}
    - {image: [300, 183], ground: [3.66, 3.05]}
    - {image: [309, 112], ground: [3.66, 12.19]}
    - {image: [311, 98], ground: [3.66, 15.24]}
    - {image: [397, 224], ground: [7.32, 0.0]}
    - {image: [387, 184], ground: [7.32, 3.05]}
    - {image: [369, 115], ground: [7.32, 12.19]}
    - {image: [364, 100], ground: [7.32, 15.24]}
    - {image: [500, 231], ground: [10.98, 0.0]}
    - {image: [474, 192], ground: [10.98, 3.05]}
    - {image: [427, 117], ground: [10.98, 12.19]}
    - {image: [418, 102], ground: [10.98, 15.24]}
