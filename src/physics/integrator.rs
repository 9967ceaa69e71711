//! Fixed-step classical Runge–Kutta (RK4).

/// A state that RK4 can advance: `advanced` forms `s + h·d`, `combine` forms
/// `(d₁ + 2d₂ + 2d₃ + d₄)/6`, `after_step` restores invariants (unit quaternion).
pub trait Integrable: Copy {
    type Derivative: Copy;
    fn advanced(&self, d: &Self::Derivative, h: f64) -> Self;
    fn combine(d: [&Self::Derivative; 4]) -> Self::Derivative;
    fn after_step(&mut self) {}
}

/// One RK4 step of length `h`. Returns the new state and the derivative at the start (k₁),
/// which callers reuse for outputs such as the IMU's acceleration.
pub fn rk4_step<S, F>(s: &S, h: f64, mut f: F) -> S
where
    S: Integrable,
    F: FnMut(&S) -> S::Derivative,
{
    let k1 = f(s);
    let k2 = f(&s.advanced(&k1, h / 2.0));
    let k3 = f(&s.advanced(&k2, h / 2.0));
    let k4 = f(&s.advanced(&k3, h));
    let mut next = s.advanced(&S::combine([&k1, &k2, &k3, &k4]), h);
    next.after_step();
    next
}
