"""Mission: the path the circle's centre follows, and progress agreed among neighbours."""

from companion.mission.path import Path, line_path, sine_path
from companion.mission.progress import Phase, ProgressInputs, advance_progress

__all__ = ["Path", "Phase", "ProgressInputs", "advance_progress", "line_path", "sine_path"]
