"""traffic-job: archived road videos in, vehicle trajectories and traffic counts in DuckDB out."""

__version__ = "0.1.0"

CLASS_NAMES: tuple[str, ...] = ("car", "bus", "truck", "van")
"""Vehicle classes of trained models, in id order (SPEC section 3)."""

UNKNOWN_CLASS = "unknown"
"""Name stored for class id -1 (or any id outside CLASS_NAMES)."""
