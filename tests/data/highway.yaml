# Camera file for the CDnet 2012 baseline/highway sequence in ../shared/data/cdnet-highway (a fixed camera over a
# two-lane road, 1700 JPEG frames of 320x240, no frame rate stated), written as one video: see
# tests/benchmarks/count_accuracy.py (--only lowres), which names it highway_20120101T000000.avi at 30 fps. The
# truth is highway_crossings.csv, taken from CDnet's hand-labelled masks (see README.md).
camera: highway
frame_size: [320, 240]
anchor: bottom_center
lines:
  - id: road
    # horizontal line across both lanes (all traffic comes toward the camera, down the image), drawn left to right
    # from the kerb to the yellow edge line; its left side is the upper side: first name = moving down
    points: [[60, 120], [265, 120]]
    directions: [toward_camera, away_from_camera]
