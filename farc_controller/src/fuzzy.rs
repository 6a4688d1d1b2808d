//! Fuzzy logic system with Gaussian sets, product inference and centre-average
//! defuzzification (paper Eqs. 9–11).
//!
//! - Eq. (9): `y_f(x) = sum_j ybar_j prod_i mu_{F_i^j}(x_i) / sum_j prod_i mu_{F_i^j}(x_i)`.
//! - Eq. (10): fuzzy basis `xi_j(x) = prod_i mu_{F_i^j}(x_i) / sum_j prod_i mu_{F_i^j}(x_i)`.
//! - Eq. (11): `y_f(x) = xi(x)^T theta`.
//!
//! The rule base is the full grid: one rule per combination of one set per input, so with
//! `k` sets on each of `d` inputs there are `m = k^d` rules (Table 2: 3 Gaussian sets,
//! centres -4, 0, 4, width 2, on `x = [q1, q2, qd1, qd2]`: 81 rules). Because the product
//! factorizes, the denominator of Eq. (10) is `prod_i sum_k mu_{i,k}(x_i)`, so `xi` is the
//! tensor product of the per-input normalized memberships; that is how it is computed
//! (no allocation, O(m) per evaluation).

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Gaussian membership `mu(x) = exp(-0.5 ((x - c) / w)^2)` (Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaussianSet {
    /// Centre `c`, in the unit of the input (rad or rad/s).
    pub centre: f64,
    /// Width `w` (standard deviation), > 0, same unit.
    pub width: f64,
}

impl GaussianSet {
    #[inline]
    pub fn membership(&self, x: f64) -> f64 {
        let z = (x - self.centre) / self.width;
        (-0.5 * z * z).exp()
    }
}

/// Which state signals feed an approximator and the fuzzy sets on each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FuzzyConfig {
    /// Indices into the state `x = [q_1..q_n, qd_1..qd_n]` (length `2n`). Table 2 uses all
    /// four signals of the two-link arm: `[0, 1, 2, 3]`.
    pub inputs: Vec<usize>,
    /// Sets on each selected input, in the same order as `inputs`.
    pub sets: Vec<Vec<GaussianSet>>,
}

impl FuzzyConfig {
    /// Table 2: three Gaussian sets (centres -4, 0, 4; width 2) on every one of the `2n`
    /// state signals.
    pub fn paper(n: usize) -> Self {
        let sets = [-4.0, 0.0, 4.0].map(|centre| GaussianSet { centre, width: 2.0 });
        FuzzyConfig {
            inputs: (0..2 * n).collect(),
            sets: vec![sets.to_vec(); 2 * n],
        }
    }

    /// Same sets (given centres and one width) on the listed inputs.
    pub fn uniform(inputs: Vec<usize>, centres: &[f64], width: f64) -> Self {
        let sets: Vec<GaussianSet> = centres
            .iter()
            .map(|&centre| GaussianSet { centre, width })
            .collect();
        let k = inputs.len();
        FuzzyConfig {
            inputs,
            sets: vec![sets; k],
        }
    }

    /// Number of rules `m` (product of the set counts).
    pub fn rules(&self) -> usize {
        self.sets.iter().map(Vec::len).product()
    }

    /// Validate against a state of dimension `state_dim = 2n`.
    pub fn validate(&self, state_dim: usize) -> Result<(), ConfigError> {
        if self.inputs.is_empty() {
            return Err(ConfigError::invalid("fuzzy.inputs", "at least one input"));
        }
        if self.inputs.len() != self.sets.len() {
            return Err(ConfigError::invalid(
                "fuzzy.sets",
                format!(
                    "one list of sets per input ({} inputs, {} lists)",
                    self.inputs.len(),
                    self.sets.len()
                ),
            ));
        }
        for &i in &self.inputs {
            if i >= state_dim {
                return Err(ConfigError::invalid(
                    "fuzzy.inputs",
                    format!("index {i} is outside the state [q, qd] of length {state_dim}"),
                ));
            }
        }
        for (k, sets) in self.sets.iter().enumerate() {
            if sets.is_empty() {
                return Err(ConfigError::invalid(
                    "fuzzy.sets",
                    format!("input {k} has no sets"),
                ));
            }
            for s in sets {
                if !(s.centre.is_finite() && s.width.is_finite() && s.width > 0.0) {
                    return Err(ConfigError::invalid(
                        "fuzzy.sets",
                        format!("input {k}: centre must be finite and width > 0, got {s:?}"),
                    ));
                }
            }
        }
        const MAX_RULES: usize = 1 << 16;
        let m = self
            .sets
            .iter()
            .try_fold(1usize, |acc, s| acc.checked_mul(s.len()));
        match m {
            Some(m) if m <= MAX_RULES => Ok(()),
            _ => Err(ConfigError::invalid(
                "fuzzy.sets",
                format!("the rule grid has more than {MAX_RULES} rules"),
            )),
        }
    }
}

/// Evaluates the fuzzy basis `xi(x)` of Eq. (10) into a preallocated buffer.
#[derive(Debug, Clone)]
pub struct FuzzyBasis {
    config: FuzzyConfig,
    /// Normalized memberships, per input: `mu_{i,k} / sum_k mu_{i,k}`.
    norm: Vec<Vec<f64>>,
    /// The basis vector `xi` (length `m`), valid after [`FuzzyBasis::evaluate`].
    xi: Vec<f64>,
}

impl FuzzyBasis {
    /// Build from a validated configuration.
    pub fn new(config: FuzzyConfig) -> Self {
        let norm = config.sets.iter().map(|s| vec![0.0; s.len()]).collect();
        let xi = vec![0.0; config.rules()];
        FuzzyBasis { config, norm, xi }
    }

    pub fn config(&self) -> &FuzzyConfig {
        &self.config
    }

    /// Number of rules `m`.
    pub fn rules(&self) -> usize {
        self.xi.len()
    }

    /// Compute `xi(x)` for the full state `x = [q, qd]`; returns it. Rule index `j` runs
    /// over the grid with the last input varying fastest.
    ///
    /// A Gaussian far outside all centres underflows to zero on every set; then that input
    /// is treated as equally in all its sets (the limit of the normalized memberships is
    /// degenerate, and this keeps `sum xi = 1` instead of producing 0/0).
    pub fn evaluate(&mut self, x: &[f64]) -> &[f64] {
        for (k, (&input, sets)) in self.config.inputs.iter().zip(&self.config.sets).enumerate() {
            let v = x[input];
            let norm = &mut self.norm[k];
            let mut sum = 0.0;
            for (slot, set) in norm.iter_mut().zip(sets) {
                *slot = set.membership(v);
                sum += *slot;
            }
            if sum > 0.0 && sum.is_finite() {
                norm.iter_mut().for_each(|m| *m /= sum);
            } else {
                let eq = 1.0 / norm.len() as f64;
                norm.iter_mut().for_each(|m| *m = eq);
            }
        }
        // Tensor product, last input fastest.
        self.xi[0] = 1.0;
        let mut len = 1;
        for norm in &self.norm {
            let k = norm.len();
            // Expand in place from the back so earlier entries are read before overwritten.
            for a in (0..len).rev() {
                let base = self.xi[a];
                for (b, m) in norm.iter().enumerate().rev() {
                    self.xi[a * k + b] = base * m;
                }
            }
            len *= k;
        }
        &self.xi
    }

    /// The basis from the last [`FuzzyBasis::evaluate`].
    pub fn xi(&self) -> &[f64] {
        &self.xi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. (10) computed literally: for every rule the product of memberships, divided by
    /// the sum over rules.
    fn literal_basis(config: &FuzzyConfig, x: &[f64]) -> Vec<f64> {
        let m = config.rules();
        let mut w = vec![0.0; m];
        for (j, wj) in w.iter_mut().enumerate() {
            let mut idx = j;
            let mut prod = 1.0;
            for (k, sets) in config.sets.iter().enumerate().rev() {
                let s = idx % sets.len();
                idx /= sets.len();
                prod *= sets[s].membership(x[config.inputs[k]]);
            }
            *wj = prod;
        }
        let sum: f64 = w.iter().sum();
        w.iter().map(|v| v / sum).collect()
    }

    #[test]
    fn factorized_basis_equals_literal_eq_10() {
        let config = FuzzyConfig::paper(2);
        assert_eq!(config.rules(), 81);
        let mut basis = FuzzyBasis::new(config.clone());
        for x in [
            [0.0, 0.0, 0.0, 0.0],
            [0.3, -1.2, 0.5, 2.0],
            [-4.5, 3.9, -0.1, 7.0],
        ] {
            let fast = basis.evaluate(&x).to_vec();
            let slow = literal_basis(&config, &x);
            for (a, b) in fast.iter().zip(&slow) {
                assert!((a - b).abs() < 1e-15, "{a} vs {b}");
            }
            assert!((fast.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn uneven_set_counts_and_input_subsets() {
        let config = FuzzyConfig {
            inputs: vec![3, 0],
            sets: vec![
                vec![
                    GaussianSet {
                        centre: -1.0,
                        width: 0.5,
                    },
                    GaussianSet {
                        centre: 1.0,
                        width: 0.5,
                    },
                ],
                vec![
                    GaussianSet {
                        centre: -2.0,
                        width: 1.0,
                    },
                    GaussianSet {
                        centre: 0.0,
                        width: 1.0,
                    },
                    GaussianSet {
                        centre: 2.0,
                        width: 1.0,
                    },
                ],
            ],
        };
        config.validate(4).unwrap();
        let mut basis = FuzzyBasis::new(config.clone());
        let x = [0.7, 9.0, 9.0, -0.2];
        let fast = basis.evaluate(&x).to_vec();
        assert_eq!(fast.len(), 6);
        let slow = literal_basis(&config, &x);
        for (a, b) in fast.iter().zip(&slow) {
            assert!((a - b).abs() < 1e-15);
        }
    }

    #[test]
    fn far_input_does_not_produce_nan() {
        let mut basis = FuzzyBasis::new(FuzzyConfig::paper(2));
        let xi = basis.evaluate(&[1e6, 0.0, -1e6, 0.0]);
        assert!(xi.iter().all(|v| v.is_finite()));
        assert!((xi.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_problem() {
        let mut c = FuzzyConfig::paper(2);
        c.inputs[0] = 4;
        assert!(c.validate(4).unwrap_err().to_string().contains("index 4"));
        let mut c = FuzzyConfig::paper(2);
        c.sets[1][0].width = 0.0;
        assert!(c.validate(4).is_err());
        let c = FuzzyConfig::uniform(vec![0, 1, 2, 3], &[0.0; 20], 1.0);
        assert!(c.validate(4).unwrap_err().to_string().contains("rules"));
    }
}
