"""The applications behind ``catgrasp demo`` (``grasp_demo``: plan a grasp for a novel mug end to end)
and ``catgrasp landscape`` (``landscape_study``: the solvers on synthetic Eq. 2 landscapes)."""
