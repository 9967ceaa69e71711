//! Hulls that meet: each vehicle's hull as an oriented box (`crate::hull::Hull`; a torpedo
//! AUV's cylinder as the box about it), pairs found by sweeping along north, their overlap by
//! the separating-axis test, and a force at the contact point that is stiff, damped and has
//! friction — pushing only, never pulling. Allocation-free once its buffers have grown.

use nalgebra::{Matrix3, Vector3, Vector6};

/// What a contact is made of: its stiffness and damping follow from the pair's masses and
/// the world's step, so that the contact's period is resolved by the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactModel {
    /// The period of the contact's spring on the pair's reduced mass (s): at least
    /// `MIN_PERIOD`, and eight world steps.
    pub period_s: f64,
    /// Of critical damping.
    pub damping_ratio: f64,
    /// Coulomb friction between hulls (wet composite and aluminium).
    pub friction: f64,
}

/// A collision between small craft lasts a few tenths of a second.
const MIN_PERIOD_S: f64 = 0.2;

impl ContactModel {
    pub fn for_step(dt_s: f64) -> ContactModel {
        ContactModel {
            period_s: MIN_PERIOD_S.max(8.0 * dt_s),
            damping_ratio: 0.7,
            friction: 0.3,
        }
    }
}

/// A hull in the world now: centre (CO, NED), body→NED rotation, half sizes, velocity of CO
/// (NED) and body rates, mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub centre: Vector3<f64>,
    pub rotation: Matrix3<f64>,
    pub half: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub rates_body: Vector3<f64>,
    pub mass: f64,
}

impl Body {
    fn radius(&self) -> f64 {
        self.half.norm()
    }

    /// The velocity (NED) of a point `p` (NED) of the body.
    fn velocity_at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let omega = self.rotation * self.rates_body;
        self.velocity + omega.cross(&(p - self.centre))
    }

    /// The point of the box farthest along `dir`.
    fn support(&self, dir: &Vector3<f64>) -> Vector3<f64> {
        let mut p = self.centre;
        for i in 0..3 {
            let axis = self.rotation.column(i);
            let s = if axis.dot(dir) >= 0.0 { 1.0 } else { -1.0 };
            p += axis * (s * self.half[i]);
        }
        p
    }
}

/// Two boxes' overlap: the depth (m) along the axis of least overlap, that axis (from `a`
/// toward `b`) and the contact point between them; `None` when they are apart.
pub fn overlap(a: &Body, b: &Body) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
    let d = b.centre - a.centre;
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let mut test = |axis: Vector3<f64>| -> bool {
        let n = axis.norm();
        if n < 1e-9 {
            // Parallel edges: their cross product says nothing.
            return true;
        }
        let l = axis / n;
        let ra: f64 = (0..3)
            .map(|i| a.half[i] * a.rotation.column(i).dot(&l).abs())
            .sum();
        let rb: f64 = (0..3)
            .map(|i| b.half[i] * b.rotation.column(i).dot(&l).abs())
            .sum();
        let along = d.dot(&l);
        let depth = ra + rb - along.abs();
        if depth < 0.0 {
            return false;
        }
        if best.is_none_or(|(x, _)| depth < x) {
            best = Some((depth, if along >= 0.0 { l } else { -l }));
        }
        true
    };
    for i in 0..3 {
        if !test(a.rotation.column(i).into()) || !test(b.rotation.column(i).into()) {
            return None;
        }
    }
    for i in 0..3 {
        for j in 0..3 {
            let axis = a.rotation.column(i).cross(&b.rotation.column(j));
            if !test(axis) {
                return None;
            }
        }
    }
    let (depth, n) = best?;
    let point = 0.5 * (a.support(&n) + b.support(&(-n)));
    Some((depth, n, point))
}

/// The force on `b` (NED, N) at the contact point; `a` feels its opposite.
pub fn force(
    model: &ContactModel,
    a: &Body,
    b: &Body,
    depth: f64,
    n: &Vector3<f64>,
    p: &Vector3<f64>,
) -> Vector3<f64> {
    let m = a.mass * b.mass / (a.mass + b.mass);
    let omega = 2.0 * std::f64::consts::PI / model.period_s;
    let k = m * omega * omega;
    let c = 2.0 * model.damping_ratio * (k * m).sqrt();
    let v = b.velocity_at(p) - a.velocity_at(p);
    let closing = -v.dot(n);
    // Pushing only: a spring and damper that would pull the hulls together lets go instead.
    let fn_ = (k * depth + c * closing).max(0.0);
    let vt = v + closing * n;
    let speed = vt.norm();
    let ft = if speed > 1e-9 {
        // Coulomb's limit, and a viscous slope below it (no chatter at rest).
        -vt / speed * (model.friction * fn_).min(c * speed)
    } else {
        Vector3::zeros()
    };
    fn_ * n + ft
}

/// A body wrench (force and moment at CO, body axes) of a force at a point, both NED.
pub fn wrench_on(body: &Body, f: &Vector3<f64>, p: &Vector3<f64>) -> Vector6<f64> {
    let rt = body.rotation.transpose();
    let f_body = rt * f;
    let m_body = rt * (p - body.centre).cross(f);
    Vector6::new(f_body.x, f_body.y, f_body.z, m_body.x, m_body.y, m_body.z)
}

/// One pair in contact this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touch {
    pub a: usize,
    pub b: usize,
    pub depth: f64,
    /// The force's size (N).
    pub force: f64,
}

/// The contacts of a world: the pairs found each step, and the wrenches they make.
#[derive(Debug, Clone, Default)]
pub struct Contacts {
    order: Vec<usize>,
    /// This step's pairs, and the last step's (for start and end events).
    pub now: Vec<Touch>,
    pub before: Vec<Touch>,
}

impl Contacts {
    /// Every pair of `bodies` in contact, and each body's contact wrench (added to
    /// `wrenches`, which the caller has zeroed).
    pub fn update(&mut self, model: &ContactModel, bodies: &[Body], wrenches: &mut [Vector6<f64>]) {
        std::mem::swap(&mut self.now, &mut self.before);
        self.now.clear();
        // Sweep along north: sorted by the box's southern extent (nearly sorted from the last
        // step: the insertion sort is then linear).
        if self.order.len() != bodies.len() {
            self.order.clear();
            self.order.extend(0..bodies.len());
        }
        let lo = |i: usize| bodies[i].centre.x - bodies[i].radius();
        insertion_sort_by(&mut self.order, |&i, &j| lo(i) < lo(j));
        for (k, &i) in self.order.iter().enumerate() {
            let hi = bodies[i].centre.x + bodies[i].radius();
            for &j in &self.order[k + 1..] {
                if lo(j) > hi {
                    break;
                }
                let (a, b) = (&bodies[i], &bodies[j]);
                if (a.centre - b.centre).norm() > a.radius() + b.radius() {
                    continue;
                }
                let Some((depth, n, p)) = overlap(a, b) else {
                    continue;
                };
                let f = force(model, a, b, depth, &n, &p);
                wrenches[j] += wrench_on(b, &f, &p);
                wrenches[i] += wrench_on(a, &(-f), &p);
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                self.now.push(Touch {
                    a,
                    b,
                    depth,
                    force: f.norm(),
                });
            }
        }
        self.now.sort_by_key(|t| (t.a, t.b));
    }

    /// Pairs that touched this step and not the last.
    pub fn started(&self) -> impl Iterator<Item = &Touch> {
        self.now
            .iter()
            .filter(|t| !self.before.iter().any(|b| (b.a, b.b) == (t.a, t.b)))
    }

    /// Pairs that touched the last step and not this one.
    pub fn ended(&self) -> impl Iterator<Item = &Touch> {
        self.before
            .iter()
            .filter(|t| !self.now.iter().any(|b| (b.a, b.b) == (t.a, t.b)))
    }
}

/// In place and without allocating; linear on input that is nearly sorted.
fn insertion_sort_by(v: &mut [usize], less: impl Fn(&usize, &usize) -> bool) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && less(&v[j], &v[j - 1]) {
            v.swap(j, j - 1);
            j -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boat(x: f64, y: f64, yaw_deg: f64) -> Body {
        let r = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, yaw_deg.to_radians());
        Body {
            centre: Vector3::new(x, y, 0.0),
            rotation: *r.matrix(),
            half: Vector3::new(1.0, 0.5, 0.3),
            velocity: Vector3::zeros(),
            rates_body: Vector3::zeros(),
            mass: 50.0,
        }
    }

    #[test]
    fn boxes_apart_touching_and_crossed() {
        assert!(overlap(&boat(0.0, 0.0, 0.0), &boat(0.0, 1.2, 0.0)).is_none());
        // Side by side, 0.1 m into each other: pushed apart along east.
        let (depth, n, p) = overlap(&boat(0.0, 0.0, 0.0), &boat(0.0, 0.9, 0.0)).unwrap();
        assert!(
            (depth - 0.1).abs() < 1e-12 && (n - Vector3::y()).norm() < 1e-12,
            "{depth} {n}"
        );
        assert!((p.y - 0.45).abs() < 1e-12);
        // Bow to bow across: one at 90°, its side into the other's bow.
        let (depth, n, _) = overlap(&boat(0.0, 0.0, 0.0), &boat(1.4, 0.0, 90.0)).unwrap();
        assert!(
            (depth - 0.1).abs() < 1e-9 && (n - Vector3::x()).norm() < 1e-9,
            "{depth} {n}"
        );
        // Rotated 45° corner toward a face: apart until the corner reaches it.
        // Its extent across is (1 + 0.5)·sin 45°.
        let corner = 1.5 * std::f64::consts::FRAC_1_SQRT_2;
        assert!(overlap(&boat(0.0, 0.0, 0.0), &boat(0.0, 0.5 + corner + 0.05, 45.0)).is_none());
        assert!(overlap(&boat(0.0, 0.0, 0.0), &boat(0.0, 0.5 + corner - 0.05, 45.0)).is_some());
    }

    #[test]
    fn the_force_pushes_damps_and_rubs_and_never_pulls() {
        let model = ContactModel::for_step(0.05);
        let a = boat(0.0, 0.0, 0.0);
        let mut b = boat(0.0, 0.9, 0.0);
        let (depth, n, p) = overlap(&a, &b).unwrap();
        let push = force(&model, &a, &b, depth, &n, &p);
        assert!(push.y > 0.0 && push.x.abs() < 1e-9);
        // Closing faster: more force; separating fast: none.
        b.velocity = Vector3::new(0.0, -0.5, 0.0);
        assert!(force(&model, &a, &b, depth, &n, &p).y > push.y);
        b.velocity = Vector3::new(0.0, 2.0, 0.0);
        assert_eq!(force(&model, &a, &b, depth, &n, &p), Vector3::zeros());
        // Sliding along the contact: friction against the slide, at most μ of the push.
        b.velocity = Vector3::new(1.0, 0.0, 0.0);
        let f = force(&model, &a, &b, depth, &n, &p);
        assert!(f.x < 0.0 && f.x.abs() <= model.friction * f.y + 1e-9);
        // The wrenches are equal and opposite and turn each about its CO.
        let w = wrench_on(&b, &f, &p);
        assert!((w[1] - f.y).abs() < 1e-9);
    }

    #[test]
    fn the_sweep_finds_only_the_pairs_that_touch() {
        let model = ContactModel::for_step(0.05);
        let bodies = [
            boat(0.0, 0.0, 0.0),
            boat(0.0, 0.9, 0.0),
            boat(10.0, 0.0, 0.0),
            boat(1.9, -0.3, 0.0),
        ];
        let mut w = vec![Vector6::zeros(); 4];
        let mut c = Contacts::default();
        c.update(&model, &bodies, &mut w);
        let pairs: Vec<(usize, usize)> = c.now.iter().map(|t| (t.a, t.b)).collect();
        assert_eq!(pairs, vec![(0, 1), (0, 3)]);
        assert_eq!(c.started().count(), 2);
        assert_eq!(w[2], Vector6::zeros());
        assert!(
            (w[0] + w[1] + w[3]).fixed_rows::<3>(0).norm() < 1e-9,
            "forces balance"
        );
        c.update(&model, &bodies[..1], &mut w[..1]);
        assert_eq!(c.ended().count(), 2);
    }
}
