//! Fixed-step classical Runge–Kutta (RK4).

/// A state that RK4 can advance: `advanced` forms `s + h·d`, `combine` forms
/// `(d₁ + 2d₂ + 2d₃ + d₄)/6`, `after_step` restores invariants (unit quaternion).
pub trait Integrable: Copy {
    type Derivative: Copy;
    fn advanced(&self, d: &Self::Derivative, h: f64) -> Self;
    fn combine(d: [&Self::Derivative; 4]) -> Self::Derivative;
    fn after_step(&mut self) {}
}

/// One RK4 step of length `h`, invariants restored (`after_step`).
pub fn rk4_step<S, F>(s: &S, h: f64, f: F) -> S
where
    S: Integrable,
    F: FnMut(&S) -> S::Derivative,
{
    let mut next = rk4_step_raw(s, h, f);
    next.after_step();
    next
}

/// One RK4 step of length `h` without `after_step`: the state as RK4 left it, so that a
/// caller can look at what renormalising would hide (a quaternion whose norm drifted, or
/// that became NaN, which renormalising replaces by the identity) before restoring it.
pub fn rk4_step_raw<S, F>(s: &S, h: f64, mut f: F) -> S
where
    S: Integrable,
    F: FnMut(&S) -> S::Derivative,
{
    let k1 = f(s);
    let k2 = f(&s.advanced(&k1, h / 2.0));
    let k3 = f(&s.advanced(&k2, h / 2.0));
    let k4 = f(&s.advanced(&k3, h));
    s.advanced(&S::combine([&k1, &k2, &k3, &k4]), h)
}
