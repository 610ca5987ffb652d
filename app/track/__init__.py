"""Tracking stage: Detections (+ frame) -> tracks, DeepSORT with the paper's width Kalman state (section 4)."""

from app.track.embedder import Embedder
from app.track.mot_tracking import TrackFileResult, track_file, track_path
from app.track.tracker import FrameTracks, Tracker

__all__ = ["Embedder", "FrameTracks", "TrackFileResult", "Tracker", "track_file", "track_path"]
