"""traffic-job: archived road videos in, vehicle trajectories and traffic counts in DuckDB out."""

__version__ = "0.1.0"

CLASS_NAMES: tuple[str, ...] = ("car", "bus", "truck", "van")
"""Vehicle classes of trained models, in id order (SPEC section 3)."""

EXTRA_CLASS_NAMES: tuple[str, ...] = ("motorcycle", "bicycle")
"""Two-wheelers a detector can keep on request (``detector.extra_classes``), with ids following CLASS_NAMES
(4, 5), stored under these names."""

STORED_CLASS_NAMES: tuple[str, ...] = (*CLASS_NAMES, *EXTRA_CLASS_NAMES)
"""Every class name a ``class`` column can hold besides ``unknown``, in id order."""

UNKNOWN_CLASS = "unknown"
"""Name stored for class id -1 (or any id outside CLASS_NAMES)."""

TRACK_LABELS: tuple[str, ...] = ("car", "van", "truck", "bus", "other", "skip")
"""What a person can say about a track in ``traffic-job ui``: a vehicle type, ``other`` (none of these types, or not
a vehicle) or ``skip`` (looked at, undecided). ``skip`` never reaches training."""

TRAINABLE_LABELS: tuple[str, ...] = TRACK_LABELS[:-1]
"""The labels the type classifier learns (every track label but ``skip``)."""
