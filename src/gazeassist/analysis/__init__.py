"""Analysis: glance statistics of teleoperation (planning and monitoring glances, object-group shares)."""

from gazeassist.analysis.glances import (
    GROUPS,
    THESIS_TOOL_SHARE,
    GlanceAnalysis,
    analyze_glances,
    control_segments,
    glance_table,
    object_group,
    pool_summaries,
    robot_motion,
)

__all__ = [
    "GROUPS", "THESIS_TOOL_SHARE", "GlanceAnalysis", "analyze_glances", "control_segments", "glance_table", "object_group",
    "pool_summaries", "robot_motion",
]
