//! Base-frame quantities of the floating base from its orientation: projected gravity, yaw and
//! world-to-base rotation of vectors. The training environment (through `tgmp.base_frame`) and
//! the runtime compute them with these functions, so both feed the policy the same numbers.
//!
//! Quaternions are `(w, x, y, z)`, base to world; every function normalises its quaternion first,
//! so a slightly unnormalised estimate (an IMU filter, a simulator's integration) gives the
//! quantities of the rotation it stands for.

/// `quat` divided by its norm.
#[must_use]
pub fn normalized(quat: &[f64; 4]) -> [f64; 4] {
    let n = quat.iter().map(|x| x * x).sum::<f64>().sqrt();
    quat.map(|v| v / n)
}

/// Gravity's direction `(0, 0, -1)` expressed in the base frame: `-R^T e_z`.
#[must_use]
pub fn projected_gravity(quat: &[f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = normalized(quat);
    // Third row of R (world <- base), negated.
    [
        -2.0 * (x * z - w * y),
        -2.0 * (y * z + w * x),
        -(1.0 - 2.0 * (x * x + y * y)),
    ]
}

/// Heading of the base about world z, rad in `(-pi, pi]`.
#[must_use]
pub fn yaw(quat: &[f64; 4]) -> f64 {
    let [w, x, y, z] = normalized(quat);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// A world-frame vector expressed in the base frame: `R^T v`.
#[must_use]
pub fn world_to_base(quat: &[f64; 4], v: &[f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = normalized(quat);
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

/// Angle between the base's z axis and the world's z axis, rad.
#[must_use]
pub fn tilt(quat: &[f64; 4]) -> f64 {
    (-projected_gravity(quat)[2]).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn gravity_and_tilt_of_pitch_and_roll() {
        assert_eq!(projected_gravity(&[1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, -1.0]);
        // Pitched forward by +a about y: gravity in the base frame is (sin a, 0, -cos a).
        let a: f64 = 0.3;
        let q = [(a / 2.0).cos(), 0.0, (a / 2.0).sin(), 0.0];
        let g = projected_gravity(&q);
        assert!(close(g[0], a.sin()) && close(g[1], 0.0) && close(g[2], -a.cos()));
        assert!(close(tilt(&q), a));
        // Rolled by b about x: gravity (0, -sin b, -cos b).
        let b: f64 = -0.5;
        let g = projected_gravity(&[(b / 2.0).cos(), (b / 2.0).sin(), 0.0, 0.0]);
        assert!(close(g[1], -b.sin()) && close(g[2], -b.cos()));
    }

    #[test]
    fn an_unnormalised_quaternion_stands_for_its_rotation() {
        let q = [0.8, 0.1, -0.3, 0.5];
        let scaled = q.map(|v| 3.0 * v);
        assert!(close(yaw(&q), yaw(&scaled)));
        let (g, gs) = (projected_gravity(&q), projected_gravity(&scaled));
        assert!((0..3).all(|i| close(g[i], gs[i])));
        assert!(
            tilt(&[2.0, 0.0, 0.0, 2.0]).abs() < 1e-7,
            "yaw does not tilt"
        );
    }

    #[test]
    fn yaw_of_a_heading_and_world_vectors_in_the_base_frame() {
        let a: f64 = 2.0;
        let q = [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()];
        assert!(close(yaw(&q), a));
        // A robot heading a sees the world's x axis at -a in its own frame.
        let v = world_to_base(&q, &[1.0, 0.0, 0.0]);
        assert!(close(v[0], a.cos()) && close(v[1], -a.sin()) && close(v[2], 0.0));
        // Gravity is the world's -z in the base frame.
        let q = normalized(&[0.8, 0.1, -0.3, 0.5]);
        let (g, v) = (projected_gravity(&q), world_to_base(&q, &[0.0, 0.0, -1.0]));
        assert!((0..3).all(|i| (g[i] - v[i]).abs() < 1e-15));
    }
}
