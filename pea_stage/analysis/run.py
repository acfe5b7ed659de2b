"""A recorded closed-loop run as the analysis reads it (defined in the core, where the
recording layer also builds it without importing the analysis)."""

from ..core.recorded_run import Completeness, RecordedRun

__all__ = ["Completeness", "RecordedRun"]
