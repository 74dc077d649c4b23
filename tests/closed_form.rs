//! The embedded model against closed-form solutions: free-free beams (Euler-Bernoulli and
//! Timoshenko), the Jeffcott rotor, the gyroscopic split of a disk rotor, and a mass on
//! Maxwell-Wiechert mounts.

use spinrig::fem::campbell::{Campbell, ModeKind, Whirl};
use spinrig::fem::eigen::C64;
use spinrig::fem::element::{Annulus, Material};
use spinrig::fem::modes::FreeFreeModes;
use spinrig::fem::response::receptance;
use spinrig::fem::rotor::{Layer, PointMass, Rotor, RotorGeometry};
use spinrig::fem::support::{MaxwellWiechert, Support};
use spinrig::fem::supported::{Fidelity, ReductionOptions, SupportedRotor};
use std::f64::consts::PI;

fn steel(youngs_modulus_pa: f64) -> Material {
    Material {
        youngs_modulus_pa,
        density_kg_m3: 7900.0,
        poisson_ratio: 0.3,
        loss_factor: 0.0,
    }
}

fn uniform_beam(length_m: f64, diameter_m: f64, material: Material, elements: usize) -> Rotor {
    RotorGeometry {
        layers: vec![Layer {
            start_m: 0.0,
            end_m: length_m,
            annulus: Annulus::from_diameters(0.0, diameter_m),
            material,
            structural: true,
        }],
        max_element_length_m: length_m / elements as f64,
        ..Default::default()
    }
    .mesh()
    .unwrap()
}

/// Natural frequencies (rad/s) of a free-free Timoshenko beam from the exact frequency equation
/// (determinant of the end conditions on the exact solution), below the shear cut-off.
fn timoshenko_free_free(length_m: f64, diameter_m: f64, m: &Material, count: usize) -> Vec<f64> {
    let a = Annulus::from_diameters(0.0, diameter_m);
    let ei = m.youngs_modulus_pa * a.second_moment_m4();
    let kga = a.shear_coefficient(m.poisson_ratio) * m.shear_modulus_pa() * a.area_m2();
    let (rho_a, rho_i) = (
        m.density_kg_m3 * a.area_m2(),
        m.density_kg_m3 * a.second_moment_m4(),
    );
    let l = length_m;
    let det = |w: f64| {
        let w2 = w * w;
        let (a2, a1, a0) = (
            ei * kga,
            ei * rho_a * w2 + rho_i * w2 * kga,
            rho_a * w2 * (rho_i * w2 - kga),
        );
        let disc = (a1 * a1 - 4.0 * a2 * a0).sqrt();
        let alpha = ((-a1 + disc) / (2.0 * a2)).sqrt();
        let beta = ((a1 + disc) / (2.0 * a2)).sqrt();
        let ra = (kga * alpha * alpha + rho_a * w2) / (kga * alpha);
        let sb = (rho_a * w2 - kga * beta * beta) / (kga * beta);
        // columns: w = cosh, sinh, cos, sin; rows: moment and shear at z = 0 and z = L
        let col = |z: f64| {
            [
                [
                    ei * ra * alpha * (alpha * z).cosh(),
                    kga * (alpha - ra) * (alpha * z).sinh(),
                ],
                [
                    ei * ra * alpha * (alpha * z).sinh(),
                    kga * (alpha - ra) * (alpha * z).cosh(),
                ],
                [
                    ei * sb * beta * (beta * z).cos(),
                    -kga * (beta + sb) * (beta * z).sin(),
                ],
                [
                    ei * sb * beta * (beta * z).sin(),
                    kga * (beta + sb) * (beta * z).cos(),
                ],
            ]
        };
        let (c0, cl) = (col(0.0), col(l));
        let mut mtx = nalgebra::Matrix4::<f64>::zeros();
        for j in 0..4 {
            mtx[(0, j)] = c0[j][0];
            mtx[(1, j)] = c0[j][1];
            mtx[(2, j)] = cl[j][0];
            mtx[(3, j)] = cl[j][1];
        }
        // normalise columns so the determinant stays in range
        for j in 0..4 {
            let n = mtx.column(j).norm();
            mtx.column_mut(j).scale_mut(1.0 / n);
        }
        mtx.determinant()
    };
    let mut roots = Vec::new();
    let mut w = 1.0;
    let mut f = det(w);
    while roots.len() < count {
        let w2 = w * 1.001;
        let f2 = det(w2);
        if f.signum() != f2.signum() {
            let (mut lo, mut hi, mut flo) = (w, w2, f);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                let fm = det(mid);
                if fm.signum() == flo.signum() {
                    lo = mid;
                    flo = fm;
                } else {
                    hi = mid;
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        w = w2;
        f = f2;
    }
    roots
}

#[test]
fn slender_free_free_beam_meets_euler_bernoulli() {
    // beta_n L of a free-free Euler-Bernoulli beam
    let beta_l = [4.730_040_7, 7.853_204_6, 10.995_607_8];
    let (l, d) = (1.0, 0.01);
    let m = steel(200e9);
    let modes = FreeFreeModes::of(&uniform_beam(l, d, m.clone(), 100)).unwrap();
    assert_eq!(modes.rigid_count, 2);
    let a = Annulus::from_diameters(0.0, d);
    let c = (m.youngs_modulus_pa * a.second_moment_m4()
        / (m.density_kg_m3 * a.area_m2() * l.powi(4)))
    .sqrt();
    for (n, bl) in beta_l.iter().enumerate() {
        let exact_hz = bl * bl * c / (2.0 * PI);
        let fem_hz = modes.elastic_freqs_hz()[n];
        let err = (fem_hz / exact_hz - 1.0).abs();
        println!(
            "EB mode {}: FEM {fem_hz:.3} Hz, exact {exact_hz:.3} Hz, error {:.4} %",
            n + 1,
            100.0 * err
        );
        assert!(err < 0.005, "mode {}: {fem_hz} vs {exact_hz}", n + 1);
    }
}

#[test]
fn stubby_free_free_beam_meets_exact_timoshenko() {
    // L/D = 3: shear and rotary inertia move the frequencies far from Euler-Bernoulli
    let (l, d) = (0.06, 0.02);
    let m = steel(200e9);
    let modes = FreeFreeModes::of(&uniform_beam(l, d, m.clone(), 60)).unwrap();
    let exact = timoshenko_free_free(l, d, &m, 3);
    let a = Annulus::from_diameters(0.0, d);
    let c = (m.youngs_modulus_pa * a.second_moment_m4()
        / (m.density_kg_m3 * a.area_m2() * l.powi(4)))
    .sqrt();
    for (n, w) in exact.iter().enumerate() {
        let exact_hz = w / (2.0 * PI);
        let fem_hz = modes.elastic_freqs_hz()[n];
        let eb_hz = [4.730_040_7f64, 7.853_204_6, 10.995_607_8][n].powi(2) * c / (2.0 * PI);
        let err = (fem_hz / exact_hz - 1.0).abs();
        println!(
            "Timoshenko mode {}: FEM {fem_hz:.1} Hz, exact {exact_hz:.1} Hz ({:.4} %), Euler-Bernoulli {eb_hz:.1} Hz",
            n + 1,
            100.0 * err
        );
        assert!(err < 0.005, "mode {}: {fem_hz} vs {exact_hz}", n + 1);
        // the check has teeth: Euler-Bernoulli is far off here
        assert!(eb_hz / exact_hz - 1.0 > 0.05);
    }
}

/// A rigid-ish shaft (E 1000 x steel) with a central disk, on two identical spring supports.
struct DiskRotor {
    model: SupportedRotor,
    mass_kg: f64,
    transverse_inertia_kg_m2: f64,
    polar_inertia_kg_m2: f64,
    half_span_m: f64,
}

fn disk_rotor(mount: MaxwellWiechert, disk_polar_kg_m2: f64) -> DiskRotor {
    let (l, d, a) = (0.2, 0.02, 0.08);
    let m = steel(2e14);
    let disk = PointMass {
        position_m: l / 2.0,
        mass_kg: 1.0,
        transverse_inertia_kg_m2: disk_polar_kg_m2 / 2.0,
        polar_inertia_kg_m2: disk_polar_kg_m2,
    };
    let rotor = RotorGeometry {
        layers: vec![Layer {
            start_m: 0.0,
            end_m: l,
            annulus: Annulus::from_diameters(0.0, d),
            material: m.clone(),
            structural: true,
        }],
        point_masses: vec![disk.clone()],
        required_nodes_m: vec![l / 2.0 - a, l / 2.0 + a],
        max_element_length_m: 0.005,
    }
    .mesh()
    .unwrap();
    let supports = [l / 2.0 - a, l / 2.0 + a]
        .iter()
        .map(|&z| Support {
            node: rotor.node_at(z).unwrap(),
            bearing_mass_kg: 1e-5,
            ball_stiffness_n_m: 1e11,
            mount: mount.clone(),
            viscous_damping_ns_m: 0.0,
        })
        .collect();
    // closed-form rigid-body properties: cylinder plus disk
    let (r, ms) = (d / 2.0, m.density_kg_m3 * PI * (d / 2.0).powi(2) * l);
    let model = SupportedRotor::new(rotor, supports, ReductionOptions::default()).unwrap();
    DiskRotor {
        model,
        mass_kg: ms + disk.mass_kg,
        transverse_inertia_kg_m2: ms * (3.0 * r * r + l * l) / 12.0 + disk.transverse_inertia_kg_m2,
        polar_inertia_kg_m2: ms * r * r / 2.0 + disk.polar_inertia_kg_m2,
        half_span_m: a,
    }
}

fn spring(k: f64) -> MaxwellWiechert {
    MaxwellWiechert {
        k0_n_m: k,
        branches: vec![],
    }
}

#[test]
fn jeffcott_critical_speed_is_sqrt_k_over_m() {
    let k = 1e6;
    for c in [0.0, 40.0] {
        let mut r = disk_rotor(spring(k), 8e-4);
        for s in &mut r.model.supports {
            s.viscous_damping_ns_m = c;
        }
        // rebuild with the damping in place
        let model = SupportedRotor::new(
            r.model.rotor.clone(),
            r.model.supports.clone(),
            ReductionOptions::default(),
        )
        .unwrap();
        let wn = (2.0 * k / r.mass_kg).sqrt();
        let zeta = 2.0 * c / (2.0 * (2.0 * k * r.mass_kg).sqrt());
        let speeds: Vec<f64> = (0..=40).map(|i| i as f64 * 2.0 * wn / 40.0).collect();
        for fidelity in [Fidelity::Reduced, Fidelity::Full] {
            let camp = Campbell::sweep(&model, fidelity, &speeds).unwrap();
            let crit = camp.critical_speeds(&model).unwrap();
            let cyl = crit
                .iter()
                .find(|c| c.kind == ModeKind::Cylindrical && c.whirl == Whirl::Forward)
                .expect("forward cylindrical critical");
            // damped natural frequency of the cylindrical mode is speed-independent
            let expected = wn * (1.0 - zeta * zeta).sqrt();
            let err = cyl.speed_rad_s / expected - 1.0;
            println!(
                "Jeffcott c = {c}: {fidelity:?} {:.4} rad/s vs {expected:.4} ({:.2e}), zeta {:.5} vs {zeta:.5}",
                cyl.speed_rad_s, err, cyl.damping_ratio
            );
            assert!(err.abs() < 1e-4, "{err}");
            assert!((cyl.damping_ratio - zeta).abs() < 1e-5);
        }
    }
}

#[test]
fn disk_rotor_forward_backward_split_is_gyroscopic() {
    let k = 1e6;
    let r = disk_rotor(spring(k), 8e-4);
    let (jt, jp) = (r.transverse_inertia_kg_m2, r.polar_inertia_kg_m2);
    let k_theta = 2.0 * k * r.half_span_m.powi(2);
    let analytic = |omega: f64| {
        // J_t w^2 - J_p Omega w - k_theta = 0
        let disc = ((jp * omega).powi(2) + 4.0 * jt * k_theta).sqrt();
        (
            (jp * omega + disc) / (2.0 * jt),
            (jp * omega - disc) / (2.0 * jt),
        )
    };
    let speeds: Vec<f64> = (0..=30).map(|i| i as f64 * 200.0).collect();
    let camp = Campbell::sweep(&r.model, Fidelity::Reduced, &speeds).unwrap();
    // in-band branches (the basis also has Ritz modes far above, at the ball stiffness)
    let conical: Vec<_> = camp
        .whirl_branches(10_000.0)
        .into_iter()
        .map(|(_, b)| b)
        .filter(|b| b.kind == ModeKind::Conical)
        .collect();
    assert_eq!(
        conical.len(),
        2,
        "one forward and one backward conical branch"
    );
    for b in conical {
        for (i, &omega) in speeds.iter().enumerate() {
            let (fw, bw) = analytic(omega);
            let expected = if b.whirl == Whirl::Forward { fw } else { bw };
            let got = b.eigenvalues[i].im;
            assert!(
                (got / expected - 1.0).abs() < 1e-3,
                "{:?} at {omega}: {got} vs {expected}",
                b.whirl
            );
        }
    }
    // forward conical critical: w = Omega, w^2 (J_t - J_p) = k_theta
    let crit = camp.critical_speeds(&r.model).unwrap();
    let fc = crit
        .iter()
        .find(|c| c.kind == ModeKind::Conical && c.whirl == Whirl::Forward)
        .unwrap();
    let expected = (k_theta / (jt - jp)).sqrt();
    println!(
        "forward conical critical {:.3} rad/s, analytic {expected:.3}",
        fc.speed_rad_s
    );
    assert!((fc.speed_rad_s / expected - 1.0).abs() < 1e-3);
    // backward conical critical: w = -Omega, w^2 (J_t + J_p) = k_theta
    let bc = crit
        .iter()
        .find(|c| c.kind == ModeKind::Conical && c.whirl == Whirl::Backward)
        .unwrap();
    let expected = (k_theta / (jt + jp)).sqrt();
    assert!((bc.speed_rad_s / expected - 1.0).abs() < 1e-3);
}

/// The seed's per-O-ring element (Table 4.5), as the prototype config holds it.
fn table_4_5() -> MaxwellWiechert {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml");
    let cfg = spinrig::config::RigConfig::load(&path).unwrap();
    spinrig::rig::configured_oring_element(&cfg, 0)
}

#[test]
fn state_space_mount_reproduces_eq_4_13() {
    // Rigid rotor on two Maxwell-Wiechert mounts: its cylindrical poles are the roots of
    // m s^2 + 2 K(s) = 0 with K(s) of eq 4.13. Multiplying out the branch denominators gives
    // a quartic; its oscillatory roots must be the state-space poles.
    let mw = table_4_5();
    let r = disk_rotor(mw.clone(), 8e-4);
    let m = r.mass_kg;
    let (a1, a2) = (
        mw.branches[0].relaxation_rate_per_s(),
        mw.branches[1].relaxation_rate_per_s(),
    );
    let (k0, k1, k2) = (
        2.0 * mw.k0_n_m,
        2.0 * mw.branches[0].stiffness_n_m,
        2.0 * mw.branches[1].stiffness_n_m,
    );
    // m s^2 (s + a1)(s + a2) + k0 (s + a1)(s + a2) + k1 s (s + a2) + k2 s (s + a1)
    let poly = [
        m,
        m * (a1 + a2),
        m * a1 * a2 + k0 + k1 + k2,
        k0 * (a1 + a2) + k1 * a2 + k2 * a1,
        k0 * a1 * a2,
    ];
    let p = |s: C64| poly.iter().fold(C64::new(0.0, 0.0), |acc, &c| acc * s + c);
    let modes = r.model.system(Fidelity::Full).eigenmodes(0.0).unwrap();
    let cyl = modes
        .iter()
        .filter(|m| m.eigenvalue.im > 0.0)
        .min_by(|a, b| a.eigenvalue.im.total_cmp(&b.eigenvalue.im))
        .unwrap();
    let s = cyl.eigenvalue;
    // polish the quartic's root next to it by Newton and compare the poles
    let dp = |s: C64| {
        poly.iter()
            .enumerate()
            .take(4)
            .fold(C64::new(0.0, 0.0), |acc, (i, &c)| {
                acc * s + c * (4 - i) as f64
            })
    };
    let mut root = s;
    for _ in 0..50 {
        root -= p(root) / dp(root);
    }
    let err = (s - root).norm() / root.norm();
    println!(
        "cylindrical pole {s:.4}, root of m s^2 + 2 K(s): {root:.4}, relative difference {err:.2e}"
    );
    // bearing masses of 1e-5 kg and balls of 1e11 N/m in series account for about 1e-5
    assert!(err < 1e-4, "{err}");
    // and the receptance follows 1 / (-w^2 m + 2 K(j w)) at the disk
    let disk = r.model.rotor.node_at(0.1).unwrap();
    let freqs = [50.0, 300.0, 1000.0, 3000.0];
    let h = receptance(&r.model, Fidelity::Reduced, 0.0, disk, disk, &freqs).unwrap();
    for (f, h) in freqs.iter().zip(h) {
        let w = 2.0 * PI * f;
        let exact =
            C64::new(1.0, 0.0) / (C64::new(-w * w * m, 0.0) + mw.complex_stiffness_at_hz(*f) * 2.0);
        // the disk also rocks a little at its own node: the point receptance of a symmetric
        // rigid rotor at its centre is purely translational
        assert!((h / exact - 1.0).norm() < 1e-3, "{f} Hz: {h} vs {exact}");
    }
}
