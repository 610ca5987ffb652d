"""Stage 1: video files -> frames (decoding, sampling, metadata, start time) and synthetic scenes."""

from app.video.reader import probe, read_frames
from app.video.scene import SceneSpec
from app.video.start_time import video_origin
from app.video.synthetic import SceneFiles, noisy_detections, render_scene

__all__ = [
    "SceneFiles",
    "SceneSpec",
    "noisy_detections",
    "probe",
    "read_frames",
    "render_scene",
    "video_origin",
]
