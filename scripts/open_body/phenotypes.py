"""Anny's phenotype -> MakeHuman macro-target weights, and its WHO-calibrated shape prior.

Re-expressed in numpy from the algorithms of anny 0.6.2 (Apache-2.0, (c) 2025 NAVER Corp.):
``anny/models/phenotype.py`` (piecewise-linear "hat" coefficients multiplied per target),
``anny/models/full_model.py`` (which macro targets exist) and ``anny/shape_distribution.py``
(age-conditioned Beta priors).  The numeric priors themselves are read at run time from the
wheel's ``data/shape_calibration/{boys,girls}.pth``.

Phenotype vector order (anny's default set, every value in [0, 1]):
    gender (0 = male, 1 = female), age, muscle, weight, height, proportions.
"""

from __future__ import annotations

import numpy as np

from pth_reader import load_pth

PHENOTYPE_LABELS = ["gender", "age", "muscle", "weight", "height", "proportions"]

VARIATIONS = {
    "gender": ["male", "female"],
    "age": ["newborn", "baby", "child", "young", "old"],
    "muscle": ["minmuscle", "averagemuscle", "maxmuscle"],
    "weight": ["minweight", "averageweight", "maxweight"],
    "height": ["minheight", "maxheight"],
    "proportions": ["idealproportions", "uncommonproportions"],
}
ANCHORS = {
    "age": np.linspace(-1.0 / 3.0, 1.0, 5),
    "gender": np.linspace(0.0, 1.0, 2),
    "muscle": np.linspace(0.0, 1.0, 3),
    "weight": np.linspace(0.0, 1.0, 3),
    "height": np.linspace(0.0, 1.0, 2),
    "proportions": np.linspace(0.0, 1.0, 2),
}
RACES = ["african", "asian", "caucasian"]
# Ages we ever evaluate are >= 0 (anny-age); the "newborn" anchor (-1/3) then always has
# coefficient 0, so the (derived) newborn targets are not needed.
AGES_USED = ["baby", "child", "young", "old"]


def macro_targets() -> list[tuple[str, tuple[tuple[str, str], ...]]]:
    """(relative target path, ((feature, variation), ...)) for every macro target used.

    Cup size and firmness stay at anny's default 0.5, where every breast target has a zero
    coefficient (no averagecup-averagefirmness target exists), so breast targets are omitted.
    """
    out = []
    for g in VARIATIONS["gender"]:
        for a in AGES_USED:
            for m in VARIATIONS["muscle"]:
                for w in VARIATIONS["weight"]:
                    out.append(
                        (
                            f"macrodetails/universal-{g}-{a}-{m}-{w}.target.gz",
                            (("gender", g), ("age", a), ("muscle", m), ("weight", w)),
                        )
                    )
    for r in RACES:
        for g in VARIATIONS["gender"]:
            for a in AGES_USED:
                out.append(
                    (
                        f"macrodetails/{r}-{g}-{a}.target.gz",
                        (("race", r), ("gender", g), ("age", a)),
                    )
                )
    for g in VARIATIONS["gender"]:
        for a in AGES_USED:
            for m in VARIATIONS["muscle"]:
                for w in VARIATIONS["weight"]:
                    for h in VARIATIONS["height"]:
                        out.append(
                            (
                                f"macrodetails/height/{g}-{a}-{m}-{w}-{h}.target.gz",
                                (
                                    ("gender", g),
                                    ("age", a),
                                    ("muscle", m),
                                    ("weight", w),
                                    ("height", h),
                                ),
                            )
                        )
    for g in VARIATIONS["gender"]:
        for a in ["child", "young", "old"]:
            for m in VARIATIONS["muscle"]:
                for w in VARIATIONS["weight"]:
                    for p in VARIATIONS["proportions"]:
                        out.append(
                            (
                                f"macrodetails/proportions/{g}-{a}-{m}-{w}-{p}.target.gz",
                                (
                                    ("gender", g),
                                    ("age", a),
                                    ("muscle", m),
                                    ("weight", w),
                                    ("proportions", p),
                                ),
                            )
                        )
    return out


def hat_coefficients(values: np.ndarray, anchors: np.ndarray, extrapolate=False) -> np.ndarray:
    """(N, len(anchors)) piecewise-linear interpolation coefficients."""
    values = np.asarray(values, dtype=np.float64)
    if not extrapolate:
        values = np.clip(values, anchors[0], anchors[-1])
    n = len(anchors)
    idx = np.clip(np.searchsorted(anchors, values, side="left"), 1, n - 1)
    lo, hi = anchors[idx - 1], anchors[idx]
    alpha = (values - lo) / (hi - lo)
    out = np.zeros((len(values), n))
    rows = np.arange(len(values))
    out[rows, idx - 1] = 1.0 - alpha
    out[rows, idx] += alpha
    return out


def macro_weights(phenotypes: np.ndarray, targets) -> np.ndarray:
    """(N, 6) phenotypes -> (N, K) coefficients of the macro targets."""
    phenotypes = np.atleast_2d(phenotypes)
    n = len(phenotypes)
    coeff = {}
    for i, label in enumerate(PHENOTYPE_LABELS):
        c = hat_coefficients(phenotypes[:, i], ANCHORS[label])
        for j, var in enumerate(VARIATIONS[label]):
            coeff[(label, var)] = c[:, j]
    for r in RACES:
        coeff[("race", r)] = np.full(n, 1.0 / 3.0)
    out = np.ones((n, len(targets)))
    for k, (_, comps) in enumerate(targets):
        for comp in comps:
            out[:, k] *= coeff[comp]
    return out


class ShapePrior:
    """Anny's SimpleShapeDistribution: age uniform in years, Beta priors given anny-age."""

    FEATURES = ["height", "weight", "muscle", "proportions"]

    def __init__(self, boys_pth: str, girls_pth: str):
        self.tables = {"boys": load_pth(boys_pth), "girls": load_pth(girls_pth)}
        mb = self.tables["boys"]["morphological_age_mapping"]
        mg = self.tables["girls"]["morphological_age_mapping"]
        for key in mb:
            assert np.array_equal(mb[key], mg[key]), key
        self.anny_age_anchors = np.asarray(mb["anny_age_anchors"], dtype=np.float64)
        self.years_anchors = np.asarray(mb["morphological_age_anchors"], dtype=np.float64)

    def years_to_age(self, years) -> np.ndarray:
        years = np.atleast_1d(np.asarray(years, dtype=np.float64))
        c = hat_coefficients(years, self.years_anchors, extrapolate=True)
        return c @ self.anny_age_anchors

    def age_to_years(self, age) -> np.ndarray:
        age = np.atleast_1d(np.asarray(age, dtype=np.float64))
        c = hat_coefficients(age, self.anny_age_anchors, extrapolate=True)
        return c @ self.years_anchors

    def beta_params(self, sex: str, feature: str, age: np.ndarray):
        t = self.tables[sex][f"conditional_{feature}_distribution"]
        c = hat_coefficients(age, np.asarray(t["age_anchors"], dtype=np.float64))
        return c @ np.asarray(t["alpha_anchors"], float), c @ np.asarray(t["beta_anchors"], float)

    def mean(self, feature: str, age: np.ndarray, gender: np.ndarray) -> np.ndarray:
        """Prior mean; a gender strictly between 0 and 1 blends the boys/girls means."""
        age = np.atleast_1d(age)
        gender = np.atleast_1d(gender)
        ab, bb = self.beta_params("boys", feature, age)
        ag, bg = self.beta_params("girls", feature, age)
        mb, mg = ab / (ab + bb), ag / (ag + bg)
        return np.where(gender <= 0.0, mb, np.where(gender >= 1.0, mg, (1 - gender) * mb + gender * mg))

    def sample(self, rng: np.random.Generator, n: int, max_years: float = 90.0):
        """(phenotypes (n, 6), years (n,)) like anny's SimpleShapeDistribution.sample."""
        years = rng.uniform(0.0, max_years, n)
        age = self.years_to_age(years)
        gender = rng.uniform(0.0, 1.0, n)
        vals = {}
        for feat in self.FEATURES:
            draws = {}
            for sex in ("boys", "girls"):
                a, b = self.beta_params(sex, feat, age)
                draws[sex] = rng.beta(np.maximum(a, 1e-6), np.maximum(b, 1e-6))
            vals[feat] = np.where(gender <= 0.5, draws["boys"], draws["girls"])
        ph = np.stack(
            [gender, age, vals["muscle"], vals["weight"], vals["height"], vals["proportions"]],
            axis=1,
        )
        return np.clip(ph, 0.0, 1.0), years
