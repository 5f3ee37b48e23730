//! Exact ground-truth geometry: capsules (spheres are capsules of zero length) and oriented
//! boxes, their minimum distances with the closest points, and ray–box intersection for the
//! camera. Closed forms (segment–segment after Ericson, *Real-Time Collision Detection* §5.1.9;
//! point–box by clamping) and, for segment–box, a golden-section search on the convex function
//! `t ↦ dist(segment(t), box)`. Tested against brute force (tests at the end of this file).
//!
//! Written here instead of taking parry3d: parry3d 0.31 has moved its API to glam types
//! (`glamx`, with `simba`/`wide` underneath), so every call would convert from the workspace's
//! nalgebra 0.35, and its ~430 source files cost minutes of compile time on this 2-core machine
//! for three closed forms.

use nalgebra::{Matrix3, Vector3};

/// A solid of the simulated world, world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// The points within `radius` of the segment `a`–`b` (a sphere when `a == b`).
    Capsule {
        /// One end of the axis.
        a: Vector3<f64>,
        /// The other end.
        b: Vector3<f64>,
        /// Radius \[m\].
        radius: f64,
    },
    /// An oriented box.
    Cuboid {
        /// Centre.
        center: Vector3<f64>,
        /// Rotation box → world (its columns are the box axes).
        rotation: Matrix3<f64>,
        /// Half extents along the box axes \[m\].
        half: Vector3<f64>,
    },
}

/// The minimum distance between two solids and where it is attained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Separation {
    /// Distance between the surfaces \[m\]; ≤ 0 when they touch or overlap (for capsules, minus
    /// the penetration depth along the axes' closest points).
    pub distance: f64,
    /// The closest point on the first solid's surface (its axis point when overlapping).
    pub on_first: Vector3<f64>,
    /// The closest point on the second solid's surface.
    pub on_second: Vector3<f64>,
}

/// Parameters `(s, t)` of the closest points `p1 + s(q1 − p1)` and `p2 + t(q2 − p2)` of two
/// segments (Ericson §5.1.9, with the degenerate cases).
pub fn closest_segment_segment(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    const EPS: f64 = 1e-18;
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > EPS * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// The point of the box nearest to `p` (p itself when inside).
fn closest_on_box(
    center: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    half: &Vector3<f64>,
    p: &Vector3<f64>,
) -> Vector3<f64> {
    let local = rotation.transpose() * (p - center);
    let clamped = Vector3::new(
        local.x.clamp(-half.x, half.x),
        local.y.clamp(-half.y, half.y),
        local.z.clamp(-half.z, half.z),
    );
    center + rotation * clamped
}

/// Surface points of two balls around axis points `c1`, `c2`.
fn balls(c1: Vector3<f64>, r1: f64, c2: Vector3<f64>, r2: f64) -> Separation {
    let d = c2 - c1;
    let n = d.norm();
    let u = if n > 0.0 { d / n } else { Vector3::z() };
    Separation { distance: n - r1 - r2, on_first: c1 + u * r1, on_second: c2 - u * r2 }
}

/// Signed distance from `p` to a box's surface: the distance to the box outside, minus the
/// depth below its nearest face inside (`‖max(l − h, 0)‖ + min(max_k(l_k − h_k), 0)` with
/// `l = |Rᵀ(p − c)|`), and the surface point that realises it.
fn box_signed_distance(
    center: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    half: &Vector3<f64>,
    p: &Vector3<f64>,
) -> (f64, Vector3<f64>) {
    let local = rotation.transpose() * (p - center);
    let excess = local.abs() - half;
    if excess.max() > 0.0 {
        let c = closest_on_box(center, rotation, half, p);
        return ((p - c).norm(), c);
    }
    // Inside: out through the nearest face.
    let k = excess.imax();
    let mut on_face = local;
    on_face[k] = half[k].copysign(local[k]);
    (excess[k], center + rotation * on_face)
}

/// The point of the segment `a`–`b` deepest into (or nearest to) a box and the box surface
/// point that realises its signed distance (golden-section search: the signed distance to a
/// convex set is convex, so it is convex along a segment).
fn segment_box(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    center: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    half: &Vector3<f64>,
) -> (f64, Vector3<f64>, Vector3<f64>) {
    let f = |t: f64| {
        let p = a + (b - a) * t;
        let (d, c) = box_signed_distance(center, rotation, half, &p);
        (d, p, c)
    };
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (f(x1).0, f(x2).0);
    // 0.618^60 ≈ 3e-13 of the segment length.
    for _ in 0..60 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = f(x1).0;
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = f(x2).0;
        }
    }
    // The ends are candidates too (the search brackets the interior only to its precision).
    [f(0.0), f(1.0), f(0.5 * (lo + hi))]
        .into_iter()
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .expect("three candidates")
}

impl Solid {
    /// A sphere.
    pub fn sphere(center: Vector3<f64>, radius: f64) -> Solid {
        Solid::Capsule { a: center, b: center, radius }
    }

    /// Whether every number is finite and every size ≥ 0.
    pub fn is_valid(&self) -> bool {
        match self {
            Solid::Capsule { a, b, radius } => {
                a.iter().chain(b.iter()).all(|x| x.is_finite()) && *radius >= 0.0
            }
            Solid::Cuboid { center, rotation, half } => {
                center.iter().chain(rotation.iter()).all(|x| x.is_finite())
                    && half.iter().all(|h| *h >= 0.0 && h.is_finite())
            }
        }
    }

    /// The signed distance to `other`: the minimum distance apart, negative when they overlap
    /// (exact for capsule–capsule, to ~1e-12 m for capsule–box; box–box is not needed by the
    /// simulator and is computed as a box against the other box's centre, a lower bound).
    /// Overlap is resolved: two capsules at `|axis distance| − r₁ − r₂`, a capsule in a box at
    /// its axis' deepest point's depth below the nearest face plus its radius.
    pub fn separation(&self, other: &Solid) -> Separation {
        match (self, other) {
            (
                Solid::Capsule { a: a1, b: b1, radius: r1 },
                Solid::Capsule { a: a2, b: b2, radius: r2 },
            ) => {
                let (s, t) = closest_segment_segment(a1, b1, a2, b2);
                balls(a1 + (b1 - a1) * s, *r1, a2 + (b2 - a2) * t, *r2)
            }
            (Solid::Capsule { a, b, radius }, Solid::Cuboid { center, rotation, half }) => {
                let (sd, p, c) = segment_box(a, b, center, rotation, half);
                let d = c - p;
                let n = d.norm();
                // Toward the box's surface outside, away from it (deeper) inside.
                let toward = if sd >= 0.0 { 1.0 } else { -1.0 };
                let on_first = if n > 0.0 { p + d * (toward * *radius / n) } else { p };
                Separation { distance: sd - radius, on_first, on_second: c }
            }
            (Solid::Cuboid { .. }, Solid::Capsule { .. }) => {
                let s = other.separation(self);
                Separation { distance: s.distance, on_first: s.on_second, on_second: s.on_first }
            }
            (Solid::Cuboid { center, .. }, Solid::Cuboid { .. }) => {
                let probe = Solid::sphere(*center, 0.0);
                let s = probe.separation(other);
                Separation { distance: s.distance, on_first: *center, on_second: s.on_second }
            }
        }
    }

    /// The signed distance from a point to the solid's surface (negative inside).
    pub fn point_distance(&self, p: &Vector3<f64>) -> f64 {
        Solid::sphere(*p, 0.0).separation(self).distance
    }
}

/// Ray parameter `t ≥ 0` of the first hit of `origin + t·dir` with a box, by slabs in the box
/// frame; 0 when the origin is inside.
pub fn ray_box(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    center: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    half: &Vector3<f64>,
) -> Option<f64> {
    let o = rotation.transpose() * (origin - center);
    let d = rotation.transpose() * dir;
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if o[k].abs() > half[k] {
                return None;
            }
        } else {
            let inv = 1.0 / d[k];
            let (mut ta, mut tb) = ((-half[k] - o[k]) * inv, (half[k] - o[k]) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(t0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn v() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
    }

    fn rotation(rx: f64, ry: f64, rz: f64) -> Matrix3<f64> {
        *nalgebra::Rotation3::from_euler_angles(rx, ry, rz).matrix()
    }

    /// Minimum over a dense sampling of both axes: an upper bound of the exact distance that
    /// converges to it with the sampling step.
    fn brute_capsules(
        a1: Vector3<f64>,
        b1: Vector3<f64>,
        a2: Vector3<f64>,
        b2: Vector3<f64>,
    ) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let p = a1 + (b1 - a1) * (i as f64 / n as f64);
            for j in 0..=n {
                let q = a2 + (b2 - a2) * (j as f64 / n as f64);
                best = best.min((p - q).norm());
            }
        }
        best
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn capsule_capsule_matches_brute_force(a1 in v(), b1 in v(), a2 in v(), b2 in v(),
                                                r1 in 0.0..0.2f64, r2 in 0.0..0.2f64) {
            let s = Solid::Capsule { a: a1, b: b1, radius: r1 }
                .separation(&Solid::Capsule { a: a2, b: b2, radius: r2 });
            let brute = brute_capsules(a1, b1, a2, b2) - r1 - r2;
            // Sampling step ≤ 2·√3/400 per axis → the brute force is at most ~0.009 too large.
            prop_assert!(s.distance <= brute + 1e-12);
            prop_assert!(brute - s.distance < 0.01, "exact {} brute {}", s.distance, brute);
            // The witness points realise the distance.
            prop_assert!(((s.on_second - s.on_first).norm() - s.distance.abs()).abs() < 1e-9);
        }

        #[test]
        fn capsule_box_matches_brute_force(a in v(), b in v(), c in v(), r in 0.0..0.2f64,
                                            h in (0.01..0.5f64, 0.01..0.5f64, 0.01..0.5f64),
                                            e in (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64)) {
            let rot = rotation(e.0, e.1, e.2);
            let half = Vector3::new(h.0, h.1, h.2);
            let s = Solid::Capsule { a, b, radius: r }
                .separation(&Solid::Cuboid { center: c, rotation: rot, half });
            // Brute force: dense samples of the axis, each point's exact signed distance (outside
            // to the nearest box point, inside minus the distance to the nearest face plane).
            let n = 4000;
            let brute = (0..=n).map(|i| {
                let p = a + (b - a) * (i as f64 / n as f64);
                let l = rot.transpose() * (p - c);
                if (0..3).all(|k| l[k].abs() <= half[k]) {
                    -(0..3).map(|k| half[k] - l[k].abs()).fold(f64::INFINITY, f64::min)
                } else {
                    (p - closest_on_box(&c, &rot, &half, &p)).norm()
                }
            }).fold(f64::INFINITY, f64::min) - r;
            prop_assert!(s.distance <= brute + 1e-9);
            prop_assert!(brute - s.distance < 1e-3, "search {} brute {}", s.distance, brute);
            // The box witness lies on (or in) the box.
            let local = rot.transpose() * (s.on_second - c);
            prop_assert!((0..3).all(|k| local[k].abs() <= half[k] + 1e-9));
        }

        #[test]
        fn ray_box_hits_the_surface(o in v(), d in v(), c in v(),
                                    h in (0.05..0.5f64, 0.05..0.5f64, 0.05..0.5f64)) {
            prop_assume!(d.norm() > 1e-3);
            let rot = rotation(0.3, -0.7, 1.1);
            let half = Vector3::new(h.0, h.1, h.2);
            let o = o * 3.0;
            let inside = |p: &Vector3<f64>, m: f64| {
                let l = rot.transpose() * (p - c);
                (0..3).all(|k| l[k].abs() <= half[k] + m)
            };
            match ray_box(&o, &d, &c, &rot, &half) {
                Some(t) => {
                    prop_assert!(inside(&(o + d * t), 1e-9));
                    if t > 0.0 {
                        // Just before the hit the ray is outside.
                        prop_assert!(!inside(&(o + d * (t - 1e-6)), 0.0));
                    }
                }
                None => {
                    // No sample along the ray is inside.
                    for i in 0..2000 {
                        prop_assert!(!inside(&(o + d * (i as f64 * 0.005)), -1e-9));
                    }
                }
            }
        }
    }

    #[test]
    fn analytical_cases() {
        // Parallel capsules 1 m apart, radii 0.1 and 0.2.
        let s = Solid::Capsule { a: Vector3::zeros(), b: Vector3::x(), radius: 0.1 }.separation(
            &Solid::Capsule {
                a: Vector3::new(0.5, 1.0, 0.0),
                b: Vector3::new(2.0, 1.0, 0.0),
                radius: 0.2,
            },
        );
        assert!((s.distance - 0.7).abs() < 1e-12);
        // A sphere above a unit box centred at the origin.
        let cube = Solid::Cuboid {
            center: Vector3::zeros(),
            rotation: Matrix3::identity(),
            half: Vector3::repeat(0.5),
        };
        let s = Solid::sphere(Vector3::new(0.0, 0.0, 2.0), 0.5).separation(&cube);
        assert!((s.distance - 1.0).abs() < 1e-9);
        assert!((s.on_second - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-9);
        // A point near a corner: √3 · 0.5 beyond the corner diagonal.
        assert!((cube.point_distance(&Vector3::repeat(1.0)) - 0.75f64.sqrt()).abs() < 1e-9);
        // Inside: the depth below the nearest face, which grows as the point goes deeper.
        assert!((cube.point_distance(&Vector3::zeros()) + 0.5).abs() < 1e-12);
        assert!((cube.point_distance(&Vector3::new(0.0, 0.0, 0.4)) + 0.1).abs() < 1e-12);
        // A capsule through the box along x at z = 0.1, 0.4 below the top face; with radius
        // 0.05 the overlap is 0.45 (its ends stick out; the deepest axis point is inside), the
        // witness on the top face.
        let rod = Solid::Capsule {
            a: Vector3::new(-2.0, 0.0, 0.1),
            b: Vector3::new(2.0, 0.0, 0.1),
            radius: 0.05,
        };
        let s = rod.separation(&cube);
        assert!((s.distance + 0.45).abs() < 1e-9, "{}", s.distance);
        assert!((s.on_second.z - 0.5).abs() < 1e-9, "{:?}", s.on_second);
        // Half as deep, half the overlap: the clearance resolves the motion inside the box.
        let shallow = Solid::Capsule {
            a: Vector3::new(-2.0, 0.0, 0.3),
            b: Vector3::new(2.0, 0.0, 0.3),
            radius: 0.05,
        };
        assert!((shallow.separation(&cube).distance + 0.25).abs() < 1e-9);
    }
}
