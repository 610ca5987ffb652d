# Camera file for ../shared/data/videos/vehicle_detection_haarcascades/video2.avi (fixed CCTV camera over a divided
# motorway, 320x240, 750 frames at 25 fps). Copy the clip under a name that carries this camera id, e.g.
# video2_20070917T120411.avi (the overlay's date and time). The truth is video2_crossings.csv (see README.md).
camera: video2
frame_size: [320, 240]
anchor: bottom_center
lines:
  - id: right_carriageway
    # horizontal line across the two lanes of the right carriageway (traffic away from the camera, up the image),
    # drawn left to right from the median to just past the edge line (the hard shoulder, where a cyclist rides,
    # is left out); its left side is the upper side: first name = moving down (toward camera)
    points: [[120, 140], [272, 140]]
    directions: [toward_camera, away_from_camera]
  - id: left_carriageway
    # vertical line across the left carriageway (traffic toward the camera, leaving at the left edge), right of the
    # overlay "PEDESTRIAN ALARM" (x < 76), drawn top to bottom; its left side is screen-right: first name = moving left
    points: [[100, 45], [100, 115]]
    directions: [toward_camera, away_from_camera]
