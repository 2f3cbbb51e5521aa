"""Simulated participants with known parameters: the detection test's observers, whose logs and
input plans go through the real app (:mod:`.observers`), the judged tests' judges
(:mod:`.judges`: each type's plugin draws its answers), and the power analysis over simulated
studies (:mod:`.power`). Builds on the judged, models and scoring wings."""
