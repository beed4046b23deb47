"""Gaze processing: multimodal gaze masks (paper eq. 1) and their slow reference implementation.

``import gabril_bench.gaze`` does not import torch; the mask functions import it when called.
"""

from gabril_bench.gaze.masks import (
    DEFAULTS,
    component_sources,
    episode_masks,
    gaze_centers,
    multimodal_gaze_masks,
)

__all__ = ["DEFAULTS", "component_sources", "episode_masks", "gaze_centers", "multimodal_gaze_masks"]
