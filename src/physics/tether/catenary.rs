//! Closed forms of a cable at rest, the references the lumped-mass line is checked against
//! and the first guess of its static shape.
//!
//! - [`ElasticCatenary`]: an elastic cable hanging under its own weight between two points
//!   (Irvine, *Cable Structures*, MIT Press 1981, §2.2, eqs. 2.24–2.25; the same equations as
//!   FAST's and MoorDyn's catenary routine): with H the horizontal tension and V_A the vertical
//!   force at end A, the point at unstretched arc s from A is
//!
//!   x(s) = (H/w)·[asinh((V_A + w·s)/H) − asinh(V_A/H)] + H·s/EA,
//!   z(s) = (H/w)·[√(1 + ((V_A + w·s)/H)²) − √(1 + (V_A/H)²)] + (V_A·s + w·s²/2)/EA,
//!
//!   (x along the span, z up) and T(s) = √(H² + (V_A + w·s)²); H and V_A from the far end's
//!   place, by Newton's method on the two equations (their Jacobian in closed form).
//! - [`DragCatenary`]: a neutrally buoyant cable across a uniform current, the current at right
//!   angles to the chord between its ends, with normal drag only. Its load c·U²·cos²θ per unit
//!   length (c = ½·ρ·d·C_dn, θ the cable's angle to the chord) is normal to it, so the tension
//!   is the same all along (dT/ds = 0), and T·dθ/ds = c·U²·cos²θ/(1 + ε) gives y'' = k·√(1 + y'²),
//!   k = c·U²/(T·(1 + ε)): the catenary y = cosh(k·x)/k, with ε = T/EA the same everywhere.

/// An elastic catenary between end A at the origin and end B at (`span`, `rise`) (m; the rise
/// up, against the load `w`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticCatenary {
    /// Load per unit unstretched length (N/m, > 0).
    pub w: f64,
    pub ea: f64,
    pub length: f64,
    /// Horizontal tension (N) and the vertical force at A (N, up; negative when the lowest
    /// point lies between the ends).
    pub h: f64,
    pub v_a: f64,
}

impl ElasticCatenary {
    /// Solves for H and V_A; `None` if the cable cannot reach or Newton does not converge.
    pub fn solve(span: f64, rise: f64, length: f64, ea: f64, w: f64) -> Option<Self> {
        if !(span > 0.0 && length > 0.0 && ea > 0.0 && w > 0.0) {
            return None;
        }
        // Jonkman's first guess (FAST's catenary routine, after Peyrot & Goulois 1979).
        let chord = (span * span + rise * rise).sqrt();
        let lambda = if length <= chord {
            0.2
        } else {
            (3.0 * ((length * length - rise * rise) / (span * span) - 1.0)).sqrt()
        };
        let mut h = (w * span / (2.0 * lambda)).abs().max(1e-6 * w * length);
        let v_b = 0.5 * w * (rise / lambda.tanh() + length);
        let mut v = v_b - w * length;
        let mut c = Self {
            w,
            ea,
            length,
            h,
            v_a: v,
        };
        for _ in 0..200 {
            c.h = h;
            c.v_a = v;
            let (x, z) = c.at(length);
            let (fx, fz) = (x - span, z - rise);
            if fx.abs() + fz.abs() < 1e-12 * chord.max(1.0) {
                return Some(c);
            }
            let [[a, b], [cc, d]] = c.jacobian();
            let det = a * d - b * cc;
            if det == 0.0 || !det.is_finite() {
                return None;
            }
            let dh = (d * fx - b * fz) / det;
            let dv = (a * fz - cc * fx) / det;
            // Keep H positive: at most halve it in one step.
            let scale = if h - dh < 0.5 * h { 0.5 * h / dh } else { 1.0 };
            h -= dh * scale;
            v -= dv * scale;
        }
        None
    }

    /// (x, z) of the point at unstretched arc `s` from A.
    pub fn at(&self, s: f64) -> (f64, f64) {
        let (h, w, ea) = (self.h, self.w, self.ea);
        let a = self.v_a / h;
        let b = (self.v_a + w * s) / h;
        let x = h / w * (b.asinh() - a.asinh()) + h * s / ea;
        let z = h / w * ((1.0 + b * b).sqrt() - (1.0 + a * a).sqrt())
            + (self.v_a * s + 0.5 * w * s * s) / ea;
        (x, z)
    }

    /// Tension at arc `s` (N).
    pub fn tension(&self, s: f64) -> f64 {
        (self.h * self.h + (self.v_a + self.w * s).powi(2)).sqrt()
    }

    /// ∂(x(L), z(L))/∂(H, V_A).
    fn jacobian(&self) -> [[f64; 2]; 2] {
        let (h, w, ea, l) = (self.h, self.w, self.ea, self.length);
        let a = self.v_a / h;
        let b = (self.v_a + w * l) / h;
        let (ra, rb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        let dx_dh = (b.asinh() - a.asinh()) / w - (b / rb - a / ra) / w + l / ea;
        let dx_dv = (1.0 / rb - 1.0 / ra) / w;
        let dz_dh = dx_dv;
        let dz_dv = (b / rb - a / ra) / w + l / ea;
        [[dx_dh, dx_dv], [dz_dh, dz_dv]]
    }
}

/// A neutrally buoyant cable with normal drag only across a uniform current (see the module's
/// doc): ends at (±span/2, 0), the cable bowed downstream (+y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DragCatenary {
    /// The tension, the same all along (N).
    pub tension: f64,
    /// Its curvature at the vertex, k = c·U²/(T·(1 + T/EA)) (1/m).
    pub k: f64,
    pub strain: f64,
    pub span: f64,
}

impl DragCatenary {
    /// `load` = c·U² = ½·ρ·d·C_dn·U² (N/m), the drag on a length at right angles to the flow.
    pub fn solve(span: f64, length: f64, ea: f64, load: f64) -> Option<Self> {
        if !(span > 0.0 && length > span && ea > 0.0 && load > 0.0) {
            return None;
        }
        // The stretched length the shape of curvature k has between the ends, less the
        // cable's: increasing in T (a taut cable is short and stretched), so bisect in T.
        let gap = |t: f64| {
            let strain = t / ea;
            let k = load / (t * (1.0 + strain));
            2.0 / k * (0.5 * k * span).sinh() - length * (1.0 + strain)
        };
        let (mut lo, mut hi) = (1e-9 * load * length, 1e-9 * load * length);
        while gap(hi) > 0.0 {
            hi *= 2.0;
            if hi > 1e3 * ea {
                return None;
            }
        }
        while gap(lo) < 0.0 {
            lo *= 0.5;
            if lo < 1e-300 {
                return None;
            }
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if gap(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let t = 0.5 * (lo + hi);
        let strain = t / ea;
        Some(Self {
            tension: t,
            k: load / (t * (1.0 + strain)),
            strain,
            span,
        })
    }

    /// (x, y) of the point at unstretched arc `s` from the end at −span/2 (y downstream of
    /// the chord).
    pub fn at(&self, s: f64) -> (f64, f64) {
        let k = self.k;
        let half = (0.5 * k * self.span).sinh() / k;
        // Stretched arc from the vertex, signed.
        let from_vertex = s * (1.0 + self.strain) - half;
        let x = (k * from_vertex).asinh() / k;
        let y_end = (0.5 * k * self.span).cosh() / k;
        let y = y_end - (1.0 + (k * from_vertex).powi(2)).sqrt() / k;
        (x, y)
    }

    /// How far the vertex lies downstream of the chord (m).
    pub fn sag(&self) -> f64 {
        ((0.5 * self.k * self.span).cosh() - 1.0) / self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_catenary_ends_where_it_was_asked_to_and_balances_its_weight() {
        let (span, rise, length, ea, w) = (30.0, 10.0, 40.0, 1e5, 4.0);
        let c = ElasticCatenary::solve(span, rise, length, ea, w).unwrap();
        let (x, z) = c.at(length);
        assert!((x - span).abs() < 1e-9 && (z - rise).abs() < 1e-9);
        // The upper end carries more than the lower: the weight between them.
        assert!(c.tension(length) > c.tension(0.0));
        // Inextensible limit: a very stiff cable's length along the curve is its own.
        let stiff = ElasticCatenary::solve(span, rise, length, 1e12, w).unwrap();
        let mut arc = 0.0;
        let mut prev = stiff.at(0.0);
        for i in 1..=10_000 {
            let p = stiff.at(length * i as f64 / 10_000.0);
            arc += ((p.0 - prev.0).powi(2) + (p.1 - prev.1).powi(2)).sqrt();
            prev = p;
        }
        assert!((arc - length).abs() < 1e-5, "{arc}");
    }

    #[test]
    fn the_drag_catenary_has_the_cable_s_stretched_length() {
        let c = DragCatenary::solve(25.0, 30.0, 5e4, 1.17).unwrap();
        let (x0, y0) = c.at(0.0);
        let (x1, y1) = c.at(30.0);
        assert!(
            (x0 + 12.5).abs() < 1e-9 && (x1 - 12.5).abs() < 1e-9,
            "{x0} {x1}"
        );
        assert!(y0.abs() < 1e-9 && y1.abs() < 1e-9);
        let (_, mid) = c.at(15.0);
        assert!((mid - c.sag()).abs() < 1e-9);
        assert!((c.tension - 1.17 / (c.k * (1.0 + c.strain))).abs() < 1e-9);
    }
}
