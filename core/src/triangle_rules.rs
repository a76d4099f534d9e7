//! Fully symmetric triangle quadrature rules with positive weights and interior points.
//!
//! These are Dunavant's rules (D. A. Dunavant, "High degree efficient symmetrical Gaussian
//! quadrature rules for the triangle", Int. J. Numer. Meth. Eng. 21, 1985) of degrees 1, 2, 4,
//! 5, 6, 8, 9 and 10, refined to 50 digits by Gauss–Newton on the moment equations and rounded to
//! the nearest `f64` by `core/tools/triangle_rules.py` (which also checks that every point lies
//! inside the triangle with a positive weight). Against the collapsed Gauss–Legendre rule of the
//! same degree they need a third fewer points (25 against 36 at degree 10), and every density
//! evaluation of a cell counts: under ρ1 and ρ2 they are most of an evaluation's time.
//!
//! A rule is stored as orbits of barycentric coordinates under the triangle's symmetries: the
//! centroid, `S21` orbits `(a, a, 1 − 2a)` of 3 points and `S111` orbits `(a, b, 1 − a − b)` of 6,
//! each with the weight of one of its points (the weights of a rule sum to 1).

/// One symmetric rule.
#[derive(Debug)]
pub(crate) struct SymmetricRule {
    /// Highest total degree of the polynomials it integrates exactly.
    pub degree: usize,
    /// Weight of the centroid (0 if the rule has no point there).
    pub centroid: f64,
    /// `(a, weight of one point)` of each orbit `(a, a, 1 − 2a)`.
    pub s21: &'static [(f64, f64)],
    /// `(a, b, weight of one point)` of each orbit `(a, b, 1 − a − b)`.
    pub s111: &'static [(f64, f64, f64)],
}

impl SymmetricRule {
    /// Number of points.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        usize::from(self.centroid != 0.0) + 3 * self.s21.len() + 6 * self.s111.len()
    }

    /// Calls `f(l1, l2, w)` for every point in a fixed order, with `(l1, l2)` the barycentric
    /// coordinates of the triangle's second and third vertices.
    pub fn for_each_point(&self, mut f: impl FnMut(f64, f64, f64)) {
        if self.centroid != 0.0 {
            f(1.0 / 3.0, 1.0 / 3.0, self.centroid);
        }
        for &(a, w) in self.s21 {
            let b = 1.0 - 2.0 * a;
            for (l1, l2) in [(a, a), (a, b), (b, a)] {
                f(l1, l2, w);
            }
        }
        for &(a, b, w) in self.s111 {
            let c = 1.0 - a - b;
            for (l1, l2) in [(a, b), (b, a), (a, c), (c, a), (b, c), (c, b)] {
                f(l1, l2, w);
            }
        }
    }
}

/// The rules, by increasing degree.
pub(crate) const SYMMETRIC_RULES: [SymmetricRule; 8] = [
    // Degree 1, 1 points.
    SymmetricRule {
        degree: 1,
        centroid: 1.0,
        s21: &[],
        s111: &[],
    },
    // Degree 2, 3 points.
    SymmetricRule {
        degree: 2,
        centroid: 0.0,
        s21: &[(0.16666666666666666, 0.3333333333333333)],
        s111: &[],
    },
    // Degree 4, 6 points.
    SymmetricRule {
        degree: 4,
        centroid: 0.0,
        s21: &[
            (0.4459484909159649, 0.22338158967801147),
            (0.09157621350977074, 0.10995174365532187),
        ],
        s111: &[],
    },
    // Degree 5, 7 points.
    SymmetricRule {
        degree: 5,
        centroid: 0.225,
        s21: &[
            (0.4701420641051151, 0.1323941527885062),
            (0.10128650732345634, 0.12593918054482714),
        ],
        s111: &[],
    },
    // Degree 6, 12 points.
    SymmetricRule {
        degree: 6,
        centroid: 0.0,
        s21: &[
            (0.24928674517091043, 0.11678627572637937),
            (0.06308901449150223, 0.05084490637020682),
        ],
        s111: &[(
            0.053145049844816945,
            0.3103524510337844,
            0.08285107561837357,
        )],
    },
    // Degree 8, 16 points.
    SymmetricRule {
        degree: 8,
        centroid: 0.14431560767778717,
        s21: &[
            (0.4592925882927232, 0.09509163426728462),
            (0.1705693077517602, 0.10321737053471824),
            (0.05054722831703098, 0.03245849762319808),
        ],
        s111: &[(
            0.008394777409957605,
            0.2631128296346381,
            0.027230314174434993,
        )],
    },
    // Degree 9, 19 points.
    SymmetricRule {
        degree: 9,
        centroid: 0.09713579628279884,
        s21: &[
            (0.4896825191987376, 0.03133470022713907),
            (0.43708959149293664, 0.07782754100477428),
            (0.18820353561903272, 0.07964773892721025),
            (0.04472951339445271, 0.02557767565869803),
        ],
        s111: &[(
            0.036838412054736286,
            0.2219629891607657,
            0.043283539377289376,
        )],
    },
    // Degree 10, 25 points.
    SymmetricRule {
        degree: 10,
        centroid: 0.09081799038275358,
        s21: &[
            (0.4855776333836574, 0.036725957756466705),
            (0.10948157548503705, 0.04532105943552794),
        ],
        s111: &[
            (
                0.14170721941487996,
                0.30793983876412095,
                0.07275791684542011,
            ),
            (
                0.025003534762686387,
                0.2466725606399027,
                0.028327242531057485,
            ),
            (
                0.009540815400299458,
                0.06680325101220026,
                0.009421666963732823,
            ),
        ],
    },
];

/// The rule of lowest degree at least `degree`, if there is one.
pub(crate) fn symmetric_rule(degree: usize) -> Option<&'static SymmetricRule> {
    SYMMETRIC_RULES.iter().find(|r| r.degree >= degree)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ x^i y^j over the reference triangle (0,0), (1,0), (0,1), divided by its area ½.
    fn monomial_mean(i: u32, j: u32) -> f64 {
        let fact = |k: u32| (1..=k).map(f64::from).product::<f64>();
        2.0 * fact(i) * fact(j) / fact(i + j + 2)
    }

    #[test]
    fn every_rule_is_exact_to_its_degree_and_not_beyond() {
        for rule in &SYMMETRIC_RULES {
            let mut count = 0;
            rule.for_each_point(|l1, l2, w| {
                assert!(w > 0.0 && l1 > 0.0 && l2 > 0.0 && l1 + l2 < 1.0);
                count += 1;
            });
            assert_eq!(count, rule.len());
            let moment = |i: u32, j: u32| {
                let mut s = 0.0;
                rule.for_each_point(|l1, l2, w| {
                    s += w * libm::pow(l1, i as f64) * libm::pow(l2, j as f64)
                });
                s
            };
            let d = rule.degree as u32;
            for i in 0..=d {
                for j in 0..=d - i {
                    let (got, exact) = (moment(i, j), monomial_mean(i, j));
                    assert!(
                        (got - exact).abs() <= 2e-15 * exact,
                        "degree {d}: x^{i} y^{j}: {got} against {exact}"
                    );
                }
            }
            // The next degree is not integrated exactly: the degree is the rule's real one.
            let missed = (0..=d + 1).any(|i| {
                let (got, exact) = (moment(i, d + 1 - i), monomial_mean(i, d + 1 - i));
                (got - exact).abs() > 1e-10 * exact
            });
            assert!(missed, "degree {d} rule is exact to degree {}", d + 1);
        }
    }

    #[test]
    fn lookup_takes_the_lowest_sufficient_degree() {
        assert_eq!(symmetric_rule(0).map(|r| r.degree), Some(1));
        assert_eq!(symmetric_rule(3).map(|r| r.degree), Some(4));
        assert_eq!(symmetric_rule(7).map(|r| r.degree), Some(8));
        assert_eq!(symmetric_rule(10).map(|r| r.len()), Some(25));
        assert!(symmetric_rule(11).is_none());
    }
}
