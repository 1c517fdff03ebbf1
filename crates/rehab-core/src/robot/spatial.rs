//! Spatial vectors in one frame (the base frame), Featherstone's notation
//! ("Rigid Body Dynamics Algorithms", 2008, ch. 2): a motion (ω, v_O) holds the angular
//! velocity and the linear velocity of the body point that coincides with the frame origin;
//! a force (n_O, f) holds the moment about the origin and the force.

#[allow(unused_imports)]
use nalgebra::ComplexField as _;
#[allow(unused_imports)]
use nalgebra::RealField as _;
use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector (ω [rad/s], v_O [m/s]) or acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Angular part.
    pub w: Vector3<f64>,
    /// Linear part at the frame origin.
    pub v: Vector3<f64>,
}

/// A spatial force vector (n_O [N·m], f [N]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Moment about the frame origin.
    pub n: Vector3<f64>,
    /// Force.
    pub f: Vector3<f64>,
}

impl Motion {
    /// Zero motion.
    #[must_use]
    #[inline]
    pub fn zero() -> Self {
        Self {
            w: Vector3::zeros(),
            v: Vector3::zeros(),
        }
    }

    /// The motion subspace of a revolute joint with unit axis `z` through point `p`:
    /// (z, p × z).
    #[must_use]
    #[inline]
    pub fn revolute(z: &Vector3<f64>, p: &Vector3<f64>) -> Self {
        Self {
            w: *z,
            v: p.cross(z),
        }
    }

    /// `self + k·other`.
    #[must_use]
    #[inline]
    pub fn add_scaled(&self, other: &Self, k: f64) -> Self {
        Self {
            w: self.w + other.w * k,
            v: self.v + other.v * k,
        }
    }

    /// Motion cross product m × s (Featherstone eq. 2.31).
    #[must_use]
    #[inline]
    pub fn cross_motion(&self, s: &Self) -> Self {
        Self {
            w: self.w.cross(&s.w),
            v: self.w.cross(&s.v) + self.v.cross(&s.w),
        }
    }

    /// Force cross product m ×* f (Featherstone eq. 2.32).
    #[must_use]
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }

    /// Power pairing m · f.
    #[must_use]
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }

    /// Linear velocity of the body point at `p` [m/s].
    #[must_use]
    #[inline]
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.v + self.w.cross(p)
    }
}

impl Force {
    /// Zero force.
    #[must_use]
    #[inline]
    pub fn zero() -> Self {
        Self {
            n: Vector3::zeros(),
            f: Vector3::zeros(),
        }
    }

    /// Sum.
    #[must_use]
    #[inline]
    pub fn add(&self, o: &Self) -> Self {
        Self {
            n: self.n + o.n,
            f: self.f + o.f,
        }
    }

    /// Difference.
    #[must_use]
    #[inline]
    pub fn sub(&self, o: &Self) -> Self {
        Self {
            n: self.n - o.n,
            f: self.f - o.f,
        }
    }
}

/// A rigid-body inertia expressed about the frame origin: mass m [kg], first moment h = m·c
/// [kg·m] and rotational inertia Ī about the origin [kg·m²] (Featherstone eq. 2.62).
/// Inertias in the same frame add.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialInertia {
    /// Mass [kg].
    pub mass: f64,
    /// First moment m·c [kg·m].
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin [kg·m²].
    pub ibar: Matrix3<f64>,
}

impl SpatialInertia {
    /// Zero inertia.
    #[must_use]
    #[inline]
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            h: Vector3::zeros(),
            ibar: Matrix3::zeros(),
        }
    }

    /// From mass, centre of mass c and inertia about the centre of mass, all in this frame
    /// (parallel-axis theorem).
    #[must_use]
    #[inline]
    pub fn from_com(mass: f64, c: &Vector3<f64>, i_com: &Matrix3<f64>) -> Self {
        let ibar = i_com + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * mass;
        Self {
            mass,
            h: c * mass,
            ibar,
        }
    }

    /// I·m.
    #[must_use]
    #[inline]
    pub fn apply(&self, m: &Motion) -> Force {
        Force {
            n: self.ibar * m.w + self.h.cross(&m.v),
            f: m.v * self.mass - self.h.cross(&m.w),
        }
    }

    /// Sum of two inertias in the same frame.
    #[must_use]
    #[inline]
    pub fn add(&self, o: &Self) -> Self {
        Self {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            ibar: self.ibar + o.ibar,
        }
    }
}
