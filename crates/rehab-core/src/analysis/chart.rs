//! Stability charts over any two parameters (Kovács & Stépán Fig. 7, and §5.3's spectral
//! radius picture), with the boundaries traced and labelled by bifurcation type.

use nalgebra::Complex;
use rayon::prelude::*;

use crate::error::RehabError;

use super::sampled::SampledLoop;
use super::sim::teaching_in_loop;
use super::teaching_in::{self, Bifurcation, TeachingIn};

/// A chart axis: `n ≥ 2` values from `min` to `max` (inclusive, increasing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// What the axis varies.
    pub param: Param,
    /// First value (units of `param`).
    pub min: f64,
    /// Last value (units of `param`).
    pub max: f64,
    /// Number of values.
    pub n: usize,
}

/// The parameters a chart can vary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Param {
    /// Dimensionless sampling time γ = ωn τ (eq. (22)).
    Gamma,
    /// Dimensionless gain p = kp s/ωn (eq. (22)).
    P,
    /// Sampling time τ [s].
    TauS,
    /// Force gain kp [s/kg].
    KpSPerKg,
    /// Relaxer stiffness s2 [N/m].
    S2NPerM,
    /// Handle mass m2 [kg].
    M2Kg,
    /// Delay d [samples] (values are rounded to whole samples).
    Delay,
}

impl Param {
    /// The parameter of a name: the CSV column ([`Self::name`]) or its short form (`gamma`,
    /// `p`, `tau`, `kp`, `s2`, `m2`, `delay`), as Python's `chart` takes them.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "gamma" => Self::Gamma,
            "p" => Self::P,
            "tau" | "tau_s" => Self::TauS,
            "kp" | "kp_s_per_kg" => Self::KpSPerKg,
            "s2" | "s2_n_per_m" => Self::S2NPerM,
            "m2" | "m2_kg" => Self::M2Kg,
            "delay" | "delay_samples" => Self::Delay,
            _ => return None,
        })
    }

    /// Column name in CSV output.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Gamma => "gamma",
            Self::P => "p",
            Self::TauS => "tau_s",
            Self::KpSPerKg => "kp_s_per_kg",
            Self::S2NPerM => "s2_n_per_m",
            Self::M2Kg => "m2_kg",
            Self::Delay => "delay_samples",
        }
    }

    /// Axis label with units.
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::Gamma => "γ = ωn·τ [1]",
            Self::P => "p = kp·s2/ωn [1]",
            Self::TauS => "τ [s]",
            Self::KpSPerKg => "kp [s/kg]",
            Self::S2NPerM => "s2 [N/m]",
            Self::M2Kg => "m2 [kg]",
            Self::Delay => "d [samples]",
        }
    }
}

impl Axis {
    /// Validate and build.
    ///
    /// # Errors
    /// [`RehabError::BadGrid`] naming the axis when `n < 2`, a bound is not finite, or
    /// `min ≥ max`.
    pub fn new(param: Param, min: f64, max: f64, n: usize) -> Result<Self, RehabError> {
        let field = param.name();
        if n < 2 {
            return Err(RehabError::BadGrid {
                field,
                reason: "needs at least 2 points",
            });
        }
        if !(min.is_finite() && max.is_finite()) {
            return Err(RehabError::BadGrid {
                field,
                reason: "bounds must be finite",
            });
        }
        if min >= max {
            return Err(RehabError::BadGrid {
                field,
                reason: "empty or reversed: need min < max",
            });
        }
        Ok(Self { param, min, max, n })
    }

    /// Parse `MIN:MAX:N`.
    ///
    /// # Errors
    /// [`RehabError::BadGrid`] when the text is not of that form or the range is invalid.
    pub fn parse(param: Param, text: &str) -> Result<Self, RehabError> {
        let bad = RehabError::BadGrid {
            field: param.name(),
            reason: "expected MIN:MAX:N, e.g. 0:3.14:400",
        };
        let parts: Vec<&str> = text.split(':').collect();
        if parts.len() != 3 {
            return Err(bad);
        }
        let min: f64 = parts[0].trim().parse().map_err(|_| bad.clone())?;
        let max: f64 = parts[1].trim().parse().map_err(|_| bad.clone())?;
        let n: usize = parts[2].trim().parse().map_err(|_| bad)?;
        Self::new(param, min, max, n)
    }

    /// The i-th value.
    #[must_use]
    pub fn value(&self, i: usize) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let f = i as f64 / (self.n - 1) as f64;
        self.min + (self.max - self.min) * f
    }

    /// All values.
    #[must_use]
    pub fn values(&self) -> Vec<f64> {
        (0..self.n).map(|i| self.value(i)).collect()
    }
}

/// The largest chart computed, in cells (x.n · y.n): 160 MB of results, and a CSV of about
/// 500 MB, well inside a workstation's memory; larger grids are refused with a message.
pub const MAX_CHART_CELLS: usize = 10_000_000;

/// How the spectral radius of a cell is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The closed form of eqs. (23)–(28) (teaching-in loop with d = 1 only).
    ClosedForm,
    /// Eigenvalues of the 3×3 map of eq. (17) (teaching-in loop with d = 1 only).
    MapEigenvalues,
    /// Eigenvalues of the general exact map (any delay, sensor mass).
    General,
}

impl Method {
    /// The method of a name: `closed-form`, `eigen` or `general` (the CLI's `--method`).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "closed-form" => Self::ClosedForm,
            "eigen" => Self::MapEigenvalues,
            "general" => Self::General,
            _ => return None,
        })
    }
}

/// One segment of a level curve, in axis units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start (x, y).
    pub a: (f64, f64),
    /// End (x, y).
    pub b: (f64, f64),
}

/// A boundary segment with the bifurcation that occurs on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundarySegment {
    /// Geometry.
    pub seg: Segment,
    /// Fold, flip or Neimark–Sacker, from the multiplier that crosses (§5.1).
    pub kind: Bifurcation,
}

/// A computed chart. Cell (i, j) is x = x.value(i), y = y.value(j), stored at `j·nx + i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// Spectral radius per cell (free-translation multiplier left out).
    pub spectral_radius: Vec<f64>,
    /// The argument of each cell's largest multiplier, stored or recomputed
    /// ([`Chart::dominant_arg`]).
    args: Args,
}

/// Where [`Chart::dominant_arg`] comes from.
#[derive(Debug, Clone, PartialEq)]
enum Args {
    /// Stored per cell, at `j·nx + i`.
    Stored(Vec<f64>),
    /// The closed form on the paper's (γ, p) axes: recomputed from eq. (23) when asked (only
    /// the boundary cells are), so that the chart's kernel takes no `atan2`.
    GammaP {
        /// γ runs along x (else along y).
        gamma_on_x: bool,
    },
}

/// A teaching-in chart: the device of [`TeachingIn`], a base gain, a delay, and two axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeachingInChart {
    /// Fixed parameters (those not on an axis).
    pub base: TeachingIn,
    /// Fixed gain kp [s/kg] when neither axis sets the gain.
    pub kp_s_per_kg: f64,
    /// Fixed delay d [samples] when no axis sets it (the paper: 1).
    pub delay_samples: usize,
    /// Mass between sensor and relaxer [kg] (0: series springs); used by [`Method::General`].
    pub ms_kg: f64,
}

#[derive(Clone, Copy)]
struct Cell {
    ti: TeachingIn,
    kp: f64,
    d: usize,
    gamma_p: Option<(f64, f64)>,
}

impl TeachingInChart {
    fn cell(&self, x: &Axis, xv: f64, y: &Axis, yv: f64) -> Cell {
        let mut c = Cell {
            ti: self.base,
            kp: self.kp_s_per_kg,
            d: self.delay_samples,
            gamma_p: None,
        };
        let mut gamma = None;
        let mut p = None;
        for (ax, v) in [(x, xv), (y, yv)] {
            match ax.param {
                Param::Gamma => gamma = Some(v),
                Param::P => p = Some(v),
                Param::TauS => c.ti.tau_s = v,
                Param::KpSPerKg => c.kp = v,
                Param::S2NPerM => c.ti.s2_n_per_m = v,
                Param::M2Kg => c.ti.m2_kg = v,
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                Param::Delay => c.d = v.round().max(0.0) as usize,
            }
        }
        if let Some(g) = gamma {
            c.ti.tau_s = g / c.ti.omega_n();
        }
        if let Some(pv) = p {
            c.kp = c.ti.kp_from_p(pv);
        }
        c.gamma_p = Some((c.ti.gamma(), c.ti.p(c.kp)));
        c
    }

    /// Compute the chart over axes `x` and `y` with `method`, in parallel over rows (rayon).
    ///
    /// # Errors
    /// [`RehabError::OutOfRange`] naming `delay` when a closed-form method is asked for with
    /// d ≠ 1 ([`RehabError::BadGrid`] naming the delay axis for a delay axis), or `tau_s`/`m2_kg`/`s2_n_per_m` when an axis reaches values ≤ 0.
    pub fn compute(&self, x: Axis, y: Axis, method: Method) -> Result<Chart, RehabError> {
        self.compute_until(x, y, method, &core::sync::atomic::AtomicBool::new(false))
    }

    /// [`TeachingInChart::compute`] that gives up between rows once `stop` is set (a
    /// Ctrl-C from Python, a deadline): a general chart of 10⁷ cells at d = 50 would run for
    /// hours.
    ///
    /// # Errors
    /// As [`TeachingInChart::compute`]; [`RehabError::Numerical`] when `stop` was set, or
    /// when a cell's map could not be built or its eigenvalues did not converge (no NaN
    /// cell is ever returned).
    pub fn compute_until(
        &self,
        x: Axis,
        y: Axis,
        method: Method,
        stop: &core::sync::atomic::AtomicBool,
    ) -> Result<Chart, RehabError> {
        use core::sync::atomic::Ordering;
        let closed = matches!(method, Method::ClosedForm | Method::MapEigenvalues);
        if closed && (self.delay_samples != 1 || x.param == Param::Delay || y.param == Param::Delay)
        {
            #[allow(clippy::cast_precision_loss)]
            return Err(if self.delay_samples == 1 {
                RehabError::BadGrid {
                    field: "delay axis",
                    reason:
                        "the closed-form and eigen methods need d = 1; use method = \"general\"",
                }
            } else {
                RehabError::out_of_range(
                    "delay",
                    self.delay_samples as f64,
                    "d = 1 with the closed-form and eigen methods; use method = \"general\" for any delay",
                )
            });
        }
        for ax in [x, y] {
            if matches!(
                ax.param,
                Param::TauS | Param::M2Kg | Param::S2NPerM | Param::Gamma
            ) && ax.min <= 0.0
            {
                return Err(RehabError::BadGrid {
                    field: ax.param.name(),
                    reason: "must stay > 0 over the whole axis",
                });
            }
        }
        // refused before anything is allocated: two f64 per cell, plus the CSV a caller writes
        if x.n.checked_mul(y.n).is_none_or(|c| c > MAX_CHART_CELLS) {
            return Err(RehabError::BadGrid {
                field: "x.n × y.n",
                reason: "at most 10 000 000 cells (the product of the two axes' N)",
            });
        }
        let mut spectral_radius = vec![0.0; x.n * y.n];
        let args;
        let dimensionless = |a: Param| matches!(a, Param::Gamma | Param::P);
        if method == Method::ClosedForm
            && dimensionless(x.param)
            && dimensionless(y.param)
            && x.param != y.param
        {
            // Fast path on the paper's own axes (eq. (23)): b1 = 1 − 2cos γ, 1 − cos γ and
            // sin γ once per γ value (three arrays), then per cell b0 = 1 − cos γ + p·sin γ
            // and the branch-free modulus of the larger root, which vectorises along a row.
            let gamma_on_x = x.param == Param::Gamma;
            let (g_axis, p_axis) = if gamma_on_x { (&x, &y) } else { (&y, &x) };
            let (mut b1, mut omc, mut sin) = (
                Vec::with_capacity(g_axis.n),
                Vec::with_capacity(g_axis.n),
                Vec::with_capacity(g_axis.n),
            );
            for i in 0..g_axis.n {
                let (s, c) = libm::sincos(g_axis.value(i));
                b1.push(1.0 - 2.0 * c);
                omc.push(1.0 - c);
                sin.push(s);
            }
            let ps = p_axis.values();
            spectral_radius
                .par_chunks_mut(x.n)
                .enumerate()
                .for_each(|(j, row)| {
                    if gamma_on_x {
                        teaching_in::dominant_modulus_row_gamma(&b1, &omc, &sin, ps[j], row);
                    } else {
                        teaching_in::dominant_modulus_row_p(b1[j], omc[j], sin[j], &ps, row);
                    }
                });
            args = Args::GammaP { gamma_on_x };
        } else {
            let mut dominant_arg = vec![0.0; x.n * y.n];
            spectral_radius
                .par_chunks_mut(x.n)
                .zip(dominant_arg.par_chunks_mut(x.n))
                .enumerate()
                .for_each(|(j, (rho_row, arg_row))| {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let yv = y.value(j);
                    for i in 0..x.n {
                        let c = self.cell(&x, x.value(i), &y, yv);
                        let (r, a) = self.eval(c, method);
                        rho_row[i] = r;
                        arg_row[i] = a;
                    }
                });
            args = Args::Stored(dominant_arg);
        }
        if stop.load(Ordering::Relaxed) {
            return Err(RehabError::Numerical {
                what: "the chart: stopped before it was complete",
            });
        }
        if spectral_radius.iter().any(|r| r.is_nan()) {
            return Err(RehabError::Numerical {
                what: "a chart cell: its map could not be built or its multipliers did not \
                       converge",
            });
        }
        Ok(Chart {
            x,
            y,
            spectral_radius,
            args,
        })
    }

    fn eval(&self, c: Cell, method: Method) -> (f64, f64) {
        match method {
            Method::ClosedForm => {
                let (g, p) = c.gamma_p.unwrap_or((c.ti.gamma(), c.ti.p(c.kp)));
                let mu = teaching_in::multipliers_23(g, p);
                dominant(&mu)
            }
            Method::MapEigenvalues => {
                let Some(ev) = teaching_in::map_eigenvalues(&c.ti.map(c.kp)) else {
                    return (f64::NAN, f64::NAN);
                };
                // leave out the multiplier nearest to +1 (free translation, μ1 = 1)
                let one = Complex::new(1.0, 0.0);
                let mut v = [ev[0], ev[1], ev[2]];
                v.sort_by(|a, b| (*a - one).norm().total_cmp(&(*b - one).norm()));
                dominant(&v[1..])
            }
            Method::General => match teaching_in_loop(&c.ti, c.kp, c.d, self.ms_kg)
                .and_then(|lp: SampledLoop| lp.map())
            {
                Ok(map) => dominant(&map.relevant_multipliers()),
                Err(_) => (f64::NAN, f64::NAN),
            },
        }
    }
}

fn dominant(mu: &[Complex<f64>]) -> (f64, f64) {
    mu.iter()
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
        .map_or((0.0, 0.0), |m| (m.norm(), m.im.abs().atan2(m.re)))
}

/// Classify a multiplier crossing by its argument: near 0 fold, near π flip, else NS.
#[must_use]
pub fn classify_crossing(arg: f64) -> Bifurcation {
    const TOL: f64 = 0.05;
    if arg < TOL {
        Bifurcation::Fold
    } else if arg > core::f64::consts::PI - TOL {
        Bifurcation::Flip
    } else {
        Bifurcation::NeimarkSacker
    }
}

impl Chart {
    /// Stable cells (spectral radius < 1).
    #[must_use]
    pub fn stable(&self) -> Vec<bool> {
        self.spectral_radius.iter().map(|&r| r < 1.0).collect()
    }

    /// The argument ∈ [0, π] [rad] of the largest relevant multiplier at cell (i, j): 0 for a
    /// fold-type real root, π for a flip, between them for a complex pair (Neimark–Sacker).
    #[must_use]
    pub fn dominant_arg(&self, i: usize, j: usize) -> f64 {
        match &self.args {
            Args::Stored(v) => v[j * self.x.n + i],
            Args::GammaP { gamma_on_x } => {
                let (g, p) = if *gamma_on_x {
                    (self.x.value(i), self.y.value(j))
                } else {
                    (self.y.value(j), self.x.value(i))
                };
                let (s, c) = libm::sincos(g);
                teaching_in::dominant_multiplier(1.0 - 2.0 * c, 1.0 - c + p * s).1
            }
        }
    }

    /// Value at cell (i, j).
    #[must_use]
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.spectral_radius[j * self.x.n + i]
    }

    /// The level curve spectral radius = `level` by marching squares (linear interpolation
    /// on cell edges).
    #[must_use]
    pub fn contour(&self, level: f64) -> Vec<Segment> {
        let (nx, ny) = (self.x.n, self.y.n);
        let mut out = Vec::new();
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                let v: Vec<f64> = corners.iter().map(|&(a, b)| self.at(a, b)).collect();
                if v.iter().any(|x| !x.is_finite()) {
                    continue;
                }
                let mut pts = Vec::with_capacity(4);
                for e in 0..4 {
                    let (ca, cb) = (corners[e], corners[(e + 1) % 4]);
                    let (va, vb) = (v[e], v[(e + 1) % 4]);
                    if (va < level) != (vb < level) {
                        let f = (level - va) / (vb - va);
                        let xa = self.x.value(ca.0);
                        let ya = self.y.value(ca.1);
                        let xb = self.x.value(cb.0);
                        let yb = self.y.value(cb.1);
                        pts.push((xa + f * (xb - xa), ya + f * (yb - ya)));
                    }
                }
                match pts.len() {
                    2 => out.push(Segment {
                        a: pts[0],
                        b: pts[1],
                    }),
                    4 => {
                        out.push(Segment {
                            a: pts[0],
                            b: pts[1],
                        });
                        out.push(Segment {
                            a: pts[2],
                            b: pts[3],
                        });
                    }
                    _ => {}
                }
            }
        }
        out
    }

    /// The stability boundary (spectral radius = 1), each segment labelled by the type of
    /// the multiplier that crosses there (taken from the unstable neighbour cell).
    #[must_use]
    pub fn boundaries(&self) -> Vec<BoundarySegment> {
        let segs = self.contour(1.0);
        segs.into_iter()
            .map(|seg| {
                let mx = 0.5 * (seg.a.0 + seg.b.0);
                let my = 0.5 * (seg.a.1 + seg.b.1);
                let kind = classify_crossing(self.arg_near_unstable(mx, my));
                BoundarySegment { seg, kind }
            })
            .collect()
    }

    fn index_of(ax: &Axis, v: f64) -> usize {
        #[allow(clippy::cast_precision_loss)]
        let f = (v - ax.min) / (ax.max - ax.min) * (ax.n - 1) as f64;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = f.floor().max(0.0) as usize;
        i.min(ax.n - 2)
    }

    fn arg_near_unstable(&self, xv: f64, yv: f64) -> f64 {
        let (i, j) = (Self::index_of(&self.x, xv), Self::index_of(&self.y, yv));
        let mut best = (f64::NEG_INFINITY, 0.0);
        for (a, b) in [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)] {
            let k = b * self.x.n + a;
            let r = self.spectral_radius[k];
            if r > best.0 {
                best = (r, self.dominant_arg(a, b));
            }
        }
        best.1
    }

    /// CSV with columns `<x>,<y>,spectral_radius,stable`, one row per cell ([`Self::write_csv`]).
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut out = Vec::with_capacity(self.x.n * self.y.n * 40);
        // writing to a Vec cannot fail, and zmij writes ASCII only
        let _ = self.write_csv(&mut out);
        String::from_utf8(out).unwrap_or_default()
    }

    /// Stream the CSV (`<x>,<y>,spectral_radius,stable`, one row per cell, x fastest) to
    /// `w`. Numbers are the shortest decimal that reads back to the same f64 (zmij), so
    /// nothing is lost and a 10⁶-cell chart takes a fraction of the time `{:e}` formatting
    /// does.
    ///
    /// # Errors
    /// `w`'s.
    pub fn write_csv<W: std::io::Write>(&self, mut w: W) -> std::io::Result<()> {
        writeln!(
            w,
            "{},{},spectral_radius,stable",
            self.x.param.name(),
            self.y.param.name()
        )?;
        let mut buf = zmij::Buffer::new();
        let xs: Vec<String> = (0..self.x.n)
            .map(|i| buf.format(self.x.value(i)).to_owned())
            .collect();
        let mut line = Vec::with_capacity(96);
        for j in 0..self.y.n {
            let yv = buf.format(self.y.value(j)).to_owned();
            for (i, xv) in xs.iter().enumerate() {
                let r = self.at(i, j);
                line.clear();
                line.extend_from_slice(xv.as_bytes());
                line.push(b',');
                line.extend_from_slice(yv.as_bytes());
                line.push(b',');
                line.extend_from_slice(buf.format(r).as_bytes());
                line.extend_from_slice(if r < 1.0 { b",1\n" } else { b",0\n" });
                w.write_all(&line)?;
            }
        }
        w.flush()
    }
}
