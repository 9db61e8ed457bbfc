//! Ordinary least squares and the sequential (type I) ANOVA table of `y ~ x1 + … + xp`, as R's
//! `anova(lm(...))` computes and prints it.
//!
//! The model matrix `X = [1, x1, …, xp]` is factored by Householder QR, `X = QR`; the effects
//! `Qᵀy` then give each term's sequential sum of squares directly (term `j`'s SS is the square
//! of effect `j`, the SS it adds after the terms before it), and the residual SS is the sum of
//! squares of the effects past the last column. This is what R's `lm` and statsmodels' `ols`
//! do, so the table agrees with theirs to rounding. F values are `MS_j / MS_res`, p-values the
//! upper tail of the F(1, n − p − 1) distribution (statrs' regularised incomplete beta, see
//! [`f_upper_tail`]).

use nalgebra::{DMatrix, DVector};
#[cfg(test)]
use statrs::distribution::{ContinuousCDF, FisherSnedecor};

/// Why a linear model could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnovaError {
    /// Too few observations for an intercept, every input and at least one residual degree of freedom.
    #[error("a linear model with {inputs} inputs needs at least {needed} observations, got {got}")]
    TooFewObservations {
        /// Inputs.
        inputs: usize,
        /// Observations needed (inputs + 2).
        needed: usize,
        /// Observations given.
        got: usize,
    },
    /// Rows of different lengths, or names that do not match the columns.
    #[error("row {row} has {got} inputs, expected {expected}")]
    Shape {
        /// Row.
        row: usize,
        /// Its length.
        got: usize,
        /// The number of names.
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("observation {row} holds a non-finite value")]
    NonFinite {
        /// Row.
        row: usize,
    },
    /// An input is constant or a linear combination of the ones before it (R would drop it as aliased).
    #[error("input {term:?} is aliased (constant or collinear with the inputs before it)")]
    Aliased {
        /// The input.
        term: String,
    },
}

/// One row of the ANOVA table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AnovaRow {
    /// Term name (the input).
    pub term: String,
    /// Degrees of freedom (1 for a numeric input).
    pub df: usize,
    /// Sequential sum of squares.
    pub sum_sq: f64,
    /// `sum_sq / df`.
    pub mean_sq: f64,
    /// `mean_sq / residual mean square` (infinite for a perfect fit).
    pub f_value: f64,
    /// `P(F(df, residual df) > f_value)`.
    pub p_value: f64,
}

/// The sequential ANOVA table of a linear model with intercept.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AnovaTable {
    /// Response name (printed in the header).
    pub response: String,
    /// One row per input, in model order.
    pub terms: Vec<AnovaRow>,
    /// Residual degrees of freedom, `n − p − 1`.
    pub residual_df: usize,
    /// Residual sum of squares.
    pub residual_sum_sq: f64,
    /// Residual mean square.
    pub residual_mean_sq: f64,
    /// Observations.
    pub observations: usize,
}

impl AnovaTable {
    /// Total sum of squares about the mean: the terms' and the residual's.
    pub fn total_sum_sq(&self) -> f64 {
        self.terms.iter().map(|t| t.sum_sq).sum::<f64>() + self.residual_sum_sq
    }

    /// Each term's share of the total sum of squares, in percent (same order as `terms`).
    pub fn percent_ss(&self) -> Vec<f64> {
        let total = self.total_sum_sq();
        self.terms.iter().map(|t| 100.0 * t.sum_sq / total).collect()
    }

    /// The residual's share of the total sum of squares, in percent.
    pub fn residual_percent_ss(&self) -> f64 {
        100.0 * self.residual_sum_sq / self.total_sum_sq()
    }

    /// R² of the full model, `1 − SS_res / SS_tot`.
    pub fn r_squared(&self) -> f64 {
        1.0 - self.residual_sum_sq / self.total_sum_sq()
    }

    /// The table as R's `print(anova(lm(y ~ x1 + …)))` shows it (default options: 5 significant
    /// digits for the sums of squares, F values rounded to 4 decimals, p-values by `format.pval`
    /// with `< 2.2e-16` below machine epsilon, significance stars and their legend).
    pub fn to_r_string(&self) -> String {
        let digits = 5;
        let mut ss: Vec<f64> = self.terms.iter().map(|t| t.sum_sq).collect();
        ss.push(self.residual_sum_sq);
        let mut ms: Vec<f64> = self.terms.iter().map(|t| t.mean_sq).collect();
        ms.push(self.residual_mean_sq);
        let ss = rformat::format_column(&rformat::zapsmall(&ss, digits), digits);
        let ms = rformat::format_column(&rformat::zapsmall(&ms, digits), digits);
        let f: Vec<f64> = self.terms.iter().map(|t| rformat::round_to(t.f_value, 4)).collect();
        let mut f = rformat::format_column(&f, digits);
        f.push(String::new());
        let mut p = rformat::format_pval(&self.terms.iter().map(|t| t.p_value).collect::<Vec<_>>(), digits - 1);
        p.push(String::new());
        let mut stars: Vec<&str> = self.terms.iter().map(|t| rformat::stars(t.p_value)).collect();
        stars.push("");
        let mut names: Vec<String> = self.terms.iter().map(|t| t.term.clone()).collect();
        names.push("Residuals".into());
        let mut df: Vec<String> = self.terms.iter().map(|t| t.df.to_string()).collect();
        df.push(self.residual_df.to_string());
        let cols: [(&str, &Vec<String>); 5] =
            [("Df", &df), ("Sum Sq", &ss), ("Mean Sq", &ms), ("F value", &f), ("Pr(>F)", &p)];
        let name_w = names.iter().map(|n| n.chars().count()).max().unwrap_or(0);
        let widths: Vec<usize> =
            cols.iter().map(|(h, v)| v.iter().map(|s| s.len()).chain([h.len()]).max().unwrap_or(0)).collect();
        let mut out = format!("Analysis of Variance Table\n\nResponse: {}\n", self.response);
        out.push_str(&" ".repeat(name_w));
        for ((h, _), &w) in cols.iter().zip(&widths) {
            out.push_str(&format!(" {h:>w$}"));
        }
        out.push_str("    \n");
        for (i, name) in names.iter().enumerate() {
            out.push_str(name);
            out.push_str(&" ".repeat(name_w - name.chars().count()));
            for ((_, v), &w) in cols.iter().zip(&widths) {
                out.push_str(&format!(" {:>w$}", v[i]));
            }
            out.push_str(&format!(" {:<3}", stars[i]));
            out.push('\n');
        }
        out.push_str("---\nSignif. codes:  0 '***' 0.001 '**' 0.01 '*' 0.05 '.' 0.1 ' ' 1\n");
        out
    }
}

/// A least-squares fit's residual sum of squares and effects `Qᵀy`.
struct Qr {
    effects: DVector<f64>,
    rss: f64,
}

/// Fits `y ~ 1 + columns` by Householder QR. `columns[j]` is input `j` over all observations.
fn qr_fit(columns: &[Vec<f64>], y: &[f64], names: &[String]) -> Result<Qr, AnovaError> {
    let n = y.len();
    let p = columns.len();
    if n < p + 2 {
        return Err(AnovaError::TooFewObservations { inputs: p, needed: p + 2, got: n });
    }
    let x = DMatrix::from_fn(n, p + 1, |i, j| if j == 0 { 1.0 } else { columns[j - 1][i] });
    let norms: Vec<f64> = x.column_iter().map(|c| c.norm()).collect();
    let qr = x.qr();
    let r = qr.r();
    for j in 1..=p {
        // R's lm pivots a column out when its remaining norm falls below tol = 1e-7 of its own.
        if !(r[(j, j)].abs() > 1e-7 * norms[j]) {
            return Err(AnovaError::Aliased { term: names.get(j - 1).cloned().unwrap_or_default() });
        }
    }
    let mut effects = DVector::from_column_slice(y);
    qr.q_tr_mul(&mut effects);
    let rss = effects.rows(p + 1, n - p - 1).norm_squared();
    Ok(Qr { effects, rss })
}

fn check(names: &[String], rows: &[Vec<f64>], y: &[f64]) -> Result<Vec<Vec<f64>>, AnovaError> {
    let p = names.len();
    for (i, (r, v)) in rows.iter().zip(y).enumerate() {
        if r.len() != p {
            return Err(AnovaError::Shape { row: i, got: r.len(), expected: p });
        }
        if !v.is_finite() || r.iter().any(|x| !x.is_finite()) {
            return Err(AnovaError::NonFinite { row: i });
        }
    }
    if rows.len() != y.len() {
        return Err(AnovaError::Shape { row: rows.len().min(y.len()), got: 0, expected: p });
    }
    Ok((0..p).map(|j| rows.iter().map(|r| r[j]).collect()).collect())
}

/// The sequential ANOVA table of `y ~ names[0] + names[1] + …` with intercept; `rows[i]` holds
/// observation `i`'s inputs in the order of `names`.
pub fn anova(response: &str, names: &[String], rows: &[Vec<f64>], y: &[f64]) -> Result<AnovaTable, AnovaError> {
    let columns = check(names, rows, y)?;
    let n = y.len();
    let p = names.len();
    let fit = qr_fit(&columns, y, names)?;
    let residual_df = n - p - 1;
    let residual_mean_sq = fit.rss / residual_df as f64;
    let terms = names
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let sum_sq = fit.effects[j + 1].powi(2);
            let f_value = if residual_mean_sq > 0.0 { sum_sq / residual_mean_sq } else { f64::INFINITY };
            let p_value = f_upper_tail(f_value, 1.0, residual_df as f64);
            AnovaRow { term: name.clone(), df: 1, sum_sq, mean_sq: sum_sq, f_value, p_value }
        })
        .collect();
    Ok(AnovaTable {
        response: response.into(),
        terms,
        residual_df,
        residual_sum_sq: fit.rss,
        residual_mean_sq,
        observations: n,
    })
}

/// `P(F(d1, d2) > f)`: the F distribution's upper tail, `I_{d2/(d2 + d1 f)}(d2/2, d1/2)`.
///
/// This is statrs' [`FisherSnedecor`](statrs::distribution::FisherSnedecor) survival function with the incomplete beta's argument
/// formed directly instead of as `1 − d1 f/(d1 f + d2)`, which loses relative precision for
/// the large F values of strong inputs (the test below checks the two agree elsewhere).
pub fn f_upper_tail(f: f64, d1: f64, d2: f64) -> f64 {
    if f.is_nan() || !(d1 > 0.0 && d2 > 0.0) {
        return f64::NAN;
    }
    if f <= 0.0 {
        return 1.0;
    }
    if f.is_infinite() {
        return 0.0;
    }
    statrs::function::beta::checked_beta_reg(d2 / 2.0, d1 / 2.0, d2 / (d2 + d1 * f)).unwrap_or(f64::NAN)
}

/// In-sample R² of the least-squares fit of `y ~ 1 + columns` (`columns[j]` over all observations).
pub fn ols_r_squared(columns: &[Vec<f64>], y: &[f64], names: &[String]) -> Result<f64, AnovaError> {
    let fit = qr_fit(columns, y, names)?;
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let tss: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    Ok(1.0 - fit.rss / tss)
}

/// R's number formatting (`format`, `zapsmall`, `format.pval`), for [`AnovaTable::to_r_string`].
mod rformat {
    /// Rounds `x` to `d` decimals.
    pub fn round_to(x: f64, d: i32) -> f64 {
        if !x.is_finite() {
            return x;
        }
        let s = format!("{x:.*}", d.max(0) as usize);
        s.parse().unwrap_or(x)
    }

    /// `zapsmall(x, digits)`: rounds to `digits − ceil(log10(max|x|))` decimals.
    pub fn zapsmall(x: &[f64], digits: i32) -> Vec<f64> {
        let mx = x.iter().filter(|v| v.is_finite()).fold(0.0f64, |m, v| m.max(v.abs()));
        let d = if mx > 0.0 { (digits - mx.log10().ceil() as i32).max(0) } else { digits };
        x.iter().map(|&v| round_to(v, d)).collect()
    }

    /// Significant digits (≤ `digits`, trailing zeros dropped) and decimal exponent of `x`
    /// rounded to `digits` significant digits.
    fn sig(x: f64, digits: usize) -> (usize, i32) {
        if x == 0.0 {
            return (1, 0);
        }
        let s = format!("{:.*e}", digits - 1, x.abs());
        let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let exp: i32 = exp.parse().unwrap_or(0);
        let mant = mant.replace('.', "");
        let nsig = mant.trim_end_matches('0').len().max(1);
        (nsig, exp)
    }

    /// `format(x, digits)` of a numeric column: a common number of decimals, fixed notation
    /// unless scientific is narrower (R's formatReal with scipen = 0). Infinite values print as `Inf`.
    pub fn format_column(x: &[f64], digits: i32) -> Vec<String> {
        let digits = digits.max(1) as usize;
        let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
        if finite.is_empty() {
            return x.iter().map(|v| special(*v)).collect();
        }
        let neg = finite.iter().any(|v| *v < 0.0) as usize;
        let (mut mxsl, mut rgt, mut mxns, mut mxe, mut mne) = (1i32, 0i32, 1usize, i32::MIN, i32::MAX);
        for &v in &finite {
            let (nsig, kp) = sig(v, digits);
            mxsl = mxsl.max(kp + 1);
            rgt = rgt.max(nsig as i32 - kp - 1);
            mxns = mxns.max(nsig);
            mxe = mxe.max(kp);
            mne = mne.min(kp);
        }
        let w_fixed = neg as i32 + mxsl + if rgt > 0 { rgt + 1 } else { 0 };
        let e_width = if mxe.abs() >= 100 || mne.abs() >= 100 { 3 } else { 2 };
        let w_sci = neg as i32 + if mxns > 1 { mxns as i32 + 1 } else { 1 } + 2 + e_width;
        x.iter()
            .map(|&v| {
                if !v.is_finite() {
                    special(v)
                } else if w_fixed <= w_sci {
                    format!("{v:.*}", rgt.max(0) as usize)
                } else {
                    sci(v, mxns - 1, e_width as usize)
                }
            })
            .collect()
    }

    fn special(v: f64) -> String {
        if v.is_nan() {
            "NaN".into()
        } else if v > 0.0 {
            "Inf".into()
        } else {
            "-Inf".into()
        }
    }

    /// `1.234e-05` style, `dec` mantissa decimals, an exponent of at least `ew` digits.
    fn sci(v: f64, dec: usize, ew: usize) -> String {
        let s = format!("{v:.dec$e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let e: i32 = e.parse().unwrap_or(0);
        let sign = if e < 0 { '-' } else { '+' };
        format!("{m}e{sign}{:0ew$}", e.abs())
    }

    /// `format.pval(p, digits, eps = 2.22e-16)`: `< 2.2e-16` below eps; values ≥ 1e-3 share one
    /// fixed format, smaller ones one scientific format.
    pub fn format_pval(p: &[f64], digits: i32) -> Vec<String> {
        let eps = f64::EPSILON;
        let fixp: Vec<bool> = p.iter().map(|&v| v == 0.0 || v.log10().floor() >= -3.0).collect();
        let fixed: Vec<f64> = p.iter().zip(&fixp).filter(|(v, f)| **f && **v >= eps).map(|(v, _)| *v).collect();
        let small: Vec<f64> = p.iter().zip(&fixp).filter(|(v, f)| !**f && **v >= eps).map(|(v, _)| *v).collect();
        let fixed_s = format_column(&fixed, digits);
        let small_s = format_column(&small, digits);
        let (mut i, mut k) = (0, 0);
        p.iter()
            .zip(&fixp)
            .map(|(&v, &f)| {
                if v < eps {
                    "< 2.2e-16".to_string()
                } else if f {
                    i += 1;
                    fixed_s[i - 1].clone()
                } else {
                    k += 1;
                    small_s[k - 1].clone()
                }
            })
            .collect()
    }

    /// R's significance stars.
    pub fn stars(p: f64) -> &'static str {
        if p < 0.001 {
            "***"
        } else if p < 0.01 {
            "**"
        } else if p < 0.05 {
            "*"
        } else if p < 0.1 {
            "."
        } else {
            " "
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn columns_format_as_r_does() {
            // format(c(817.71, 37.59, 201.94), digits = 5) in R.
            assert_eq!(format_column(&[817.71, 37.59, 201.94], 5), ["817.71", " 37.59", "201.94"].map(|s| s.trim()));
            assert_eq!(format_column(&[113.3751, 5.2119], 5), ["113.3751", "5.2119"]);
            assert_eq!(format_column(&[1.5e-11, 2.25e-9], 4), ["1.50e-11", "2.25e-09"]);
            assert_eq!(format_pval(&[1e-20, 0.0304, 5.5e-11], 4), ["< 2.2e-16", "0.0304", "5.5e-11"]);
            assert_eq!(zapsmall(&[817.7123, 7.2119], 5), [817.71, 7.21]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(p: usize) -> Vec<String> {
        (1..=p).map(|j| format!("x{j}")).collect()
    }

    #[test]
    fn sequential_sums_of_squares_add_up_and_follow_the_order() {
        // y depends on x1 only; x2 = x1 + small noise is correlated with it.
        let rows: Vec<Vec<f64>> = (0..20)
            .map(|i| {
                let a = i as f64 / 19.0;
                vec![a, a + 0.1 * ((i * 7 % 5) as f64 - 2.0)]
            })
            .collect();
        let y: Vec<f64> = rows.iter().enumerate().map(|(i, r)| 3.0 * r[0] + 0.05 * ((i * 3 % 7) as f64)).collect();
        let t = anova("y", &names(2), &rows, &y).expect("fits");
        let mean = y.iter().sum::<f64>() / 20.0;
        let tss: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
        assert!((t.total_sum_sq() - tss).abs() < 1e-10 * tss);
        assert!(t.terms[0].sum_sq > 100.0 * t.terms[1].sum_sq);
        let reversed: Vec<Vec<f64>> = rows.iter().map(|r| vec![r[1], r[0]]).collect();
        let t2 = anova("y", &names(2), &reversed, &y).expect("fits");
        // Entered first, the correlated x2 takes most of x1's share: type I SS depend on order.
        assert!(t2.terms[0].sum_sq > t.terms[1].sum_sq * 10.0);
        assert_eq!((t.residual_df, t.observations), (17, 20));
        assert!(t.terms[0].p_value < 1e-10 && t.terms[0].p_value > 0.0);
        assert!(t.to_r_string().contains("Residuals 17"));
    }

    #[test]
    fn the_upper_tail_is_statrs_fisher_snedecor_survival() {
        for (f, d1, d2) in [(0.3, 1.0, 10.0), (2.5, 1.0, 40.0), (17.0, 3.0, 120.0), (80.0, 1.0, 7.0)] {
            let reference = FisherSnedecor::new(d1, d2).expect("valid").sf(f);
            assert!((f_upper_tail(f, d1, d2) - reference).abs() <= 1e-12 * reference, "{f} {d1} {d2}");
        }
        assert_eq!((f_upper_tail(0.0, 1.0, 5.0), f_upper_tail(f64::INFINITY, 1.0, 5.0)), (1.0, 0.0));
    }

    #[test]
    fn bad_inputs_get_typed_errors() {
        let rows = vec![vec![1.0, 2.0]; 3];
        assert!(matches!(
            anova("y", &names(2), &rows, &[1.0, 2.0, 3.0]),
            Err(AnovaError::TooFewObservations { needed: 4, .. })
        ));
        let rows: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64, 2.0 * i as f64]).collect();
        let y: Vec<f64> = (0..6).map(|i| (i * i) as f64).collect();
        assert!(matches!(anova("y", &names(2), &rows, &y), Err(AnovaError::Aliased { term }) if term == "x2"));
        let mut rows = rows;
        rows[2][0] = f64::NAN;
        assert!(matches!(anova("y", &names(2), &rows, &y), Err(AnovaError::NonFinite { row: 2 })));
    }
}
