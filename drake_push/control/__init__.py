"""Control stage: the Reactive Pushing Strategy."""

from drake_push.control.rps import (
    ReactivePushingController,
    RpsMode,
    RpsParams,
    adaptive_rate,
    contact_point_error,
    heading_error,
    next_mode,
    rps_twist,
    wrap_angle,
)

__all__ = [
    "ReactivePushingController",
    "RpsMode",
    "RpsParams",
    "adaptive_rate",
    "contact_point_error",
    "heading_error",
    "next_mode",
    "rps_twist",
    "wrap_angle",
]
