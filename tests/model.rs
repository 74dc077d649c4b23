//! Model features beyond the closed-form cases: layered sections, the three active-part
//! models, mounts with any number of branches, free-free accelerance, supported receptance.

use nalgebra::{DMatrix, DVector};
use spinrig::config::{ActivePartModel, RigConfig};
use spinrig::fem::eigen::C64;
use spinrig::fem::element::{Annulus, Material};
use spinrig::fem::modes::FreeFreeModes;
use spinrig::fem::response::receptance;
use spinrig::fem::rotor::{Layer, RotorGeometry};
use spinrig::fem::support::{MaxwellBranch, MaxwellWiechert};
use spinrig::fem::supported::Fidelity;
use spinrig::rig::{RPM, RigModel};
use std::f64::consts::PI;
use std::path::Path;

fn load(name: &str) -> RigConfig {
    RigConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("rig-configs")
            .join(name),
    )
    .unwrap()
}

fn steel() -> Material {
    Material {
        youngs_modulus_pa: 200e9,
        density_kg_m3: 7900.0,
        poisson_ratio: 0.28,
        loss_factor: 1e-3,
    }
}

#[test]
fn a_core_and_a_tube_of_one_material_make_a_solid_shaft() {
    let layer = |inner: f64, outer: f64| Layer {
        start_m: 0.0,
        end_m: 0.1,
        annulus: Annulus::from_diameters(inner, outer),
        material: steel(),
        structural: true,
    };
    let mesh = |layers| {
        RotorGeometry {
            layers,
            max_element_length_m: 0.002,
            ..Default::default()
        }
        .mesh()
        .unwrap()
    };
    let solid = FreeFreeModes::of(&mesh(vec![layer(0.0, 0.02)])).unwrap();
    let layered = FreeFreeModes::of(&mesh(vec![layer(0.0, 0.008), layer(0.008, 0.02)])).unwrap();
    for (a, b) in solid
        .elastic_freqs_hz()
        .iter()
        .zip(layered.elastic_freqs_hz())
        .take(4)
    {
        assert!((a / b - 1.0).abs() < 1e-10, "{a} vs {b}");
    }
}

#[test]
fn the_three_active_part_models_order_as_the_seed_found() {
    // non-structural (mass only) < semi-structural (shaft at 350 GPa) < structural (the full
    // stiffness of the laminate): the seed's 3.3 picks the middle one
    let mut freqs = Vec::new();
    for model in [
        ActivePartModel::NonStructural,
        ActivePartModel::SemiStructural,
        ActivePartModel::Structural,
    ] {
        let mut cfg = load("free-free.toml");
        if let Some(a) = cfg.active_part.as_mut() {
            a.model = model;
        }
        let m = RigModel::build(&cfg).unwrap();
        let f = FreeFreeModes::of(&m.free_rotor()).unwrap();
        println!(
            "{model:?}: {:.0} Hz, {:.0} Hz, mass {:.1} g",
            f.elastic_freqs_hz()[0],
            f.elastic_freqs_hz()[1],
            m.rotor_mass_kg() * 1e3
        );
        freqs.push((
            f.elastic_freqs_hz()[0],
            f.elastic_freqs_hz()[1],
            m.rotor_mass_kg(),
        ));
    }
    assert!(freqs[0].0 < freqs[1].0 && freqs[1].0 < freqs[2].0);
    assert!(freqs[0].1 < freqs[1].1 && freqs[1].1 < freqs[2].1);
    // the modelling choice moves stiffness, never mass
    assert!((freqs[0].2 - freqs[2].2).abs() < 1e-12 && (freqs[1].2 - freqs[2].2).abs() < 1e-12);
}

/// O-ring mounts of three Maxwell branches (the prototype's have two).
fn three_branch_mounts() -> MaxwellWiechert {
    MaxwellWiechert {
        k0_n_m: 2.0e5,
        branches: vec![
            MaxwellBranch {
                stiffness_n_m: 1.0e6,
                damping_ns_m: 60.0,
            },
            MaxwellBranch {
                stiffness_n_m: 5.0e5,
                damping_ns_m: 400.0,
            },
            MaxwellBranch {
                stiffness_n_m: 7.0e5,
                damping_ns_m: 3.0e3,
            },
        ],
    }
}

#[test]
fn mounts_with_three_branches_reproduce_their_complex_stiffness() {
    // the prototype on three-branch mounts: the condensed dynamic stiffness at the bearing
    // equals eq 4.12 with three branches
    let cfg = load("etc-prototype.toml");
    let mw = three_branch_mounts();
    let model = RigModel::build_with_orings(&cfg, &[mw.clone(), mw.clone()]).unwrap();
    let sr = model.supported.as_ref().unwrap();
    assert_eq!(sr.full.internal_state_count(), 6);
    for f in [100.0, 1000.0, 5000.0] {
        let w = 2.0 * PI * f;
        let d = sr.full.dynamic_stiffness(w, 0.0);
        let b = sr.bearing_dof(0);
        // the bearing row: mass, ball spring and the mount; the mount part is what is left
        // after removing -w^2 m_b and the ball stiffness
        let s = &sr.supports[0];
        let mount = d[(b, b)] + w * w * s.bearing_mass_kg - s.ball_stiffness_n_m;
        let exact = mw.in_parallel(2.0).complex_stiffness_at_hz(f);
        assert!(
            (mount / exact - 1.0).norm() < 1e-9,
            "{f} Hz: {mount} vs {exact}"
        );
    }
    // and every pole is stable
    assert!(
        sr.reduced
            .eigenmodes(100e3 * RPM)
            .unwrap()
            .iter()
            .all(|m| m.eigenvalue.re < 0.0)
    );
}

#[test]
fn free_free_accelerance_is_the_direct_solution_and_has_the_mass_line() {
    let m = RigModel::build(&load("free-free.toml")).unwrap();
    let rotor = m.free_rotor();
    let all = FreeFreeModes::of(&rotor).unwrap();
    // the modes to 26 kHz (four times the hammer band's top) and the others' flexibility
    let mats = rotor.matrices();
    let (i, j) = (
        2 * rotor.node_at(0.0).unwrap(),
        2 * rotor.node_at(0.093).unwrap(),
    );
    let kept = FreeFreeModes::up_to(&rotor, 26_000.0, &[i, j]).unwrap();
    assert!(kept.freqs_hz.len() < all.freqs_hz.len() / 4);
    // direct: A = -w^2 e_i^T (K + j K'' - w^2 M)^-1 e_j, solved on the full matrices
    let freqs = [700.0, 2500.0, 2967.0, 4000.0, 6500.0, 8000.0];
    let modal = all.accelerance(i, j, &freqs);
    let truncated = kept.accelerance(i, j, &freqs);
    for ((f, a), t) in freqs.iter().zip(&modal).zip(&truncated) {
        let w2 = (2.0 * PI * f).powi(2);
        let n = rotor.dof_count();
        let d = DMatrix::from_fn(n, n, |r, c| {
            C64::new(
                mats.stiffness[(r, c)] - w2 * mats.mass[(r, c)],
                mats.hysteretic[(r, c)],
            )
        });
        let mut e = DVector::zeros(n);
        e[j] = C64::new(1.0, 0.0);
        let x = d.lu().solve(&e).unwrap();
        let direct = x[i] * (-w2);
        assert!(
            (a / direct - 1.0).norm() < 1e-6,
            "{f} Hz: modal {a} vs direct {direct}"
        );
        println!(
            "{f} Hz: modes to 26 kHz and residual {:.2e} off the direct solution",
            (t / direct - 1.0).norm()
        );
        assert!(
            (t / direct - 1.0).norm() < 1e-4,
            "{f} Hz: modes to 26 kHz {t} vs direct {direct}"
        );
    }
    // far below the first mode the rotor is rigid: A = 1/m + (z_i - z_g)(z_j - z_g) / J_g
    let (mass, zg, jg) = {
        let n = rotor.dof_count();
        let t = DVector::from_fn(n, |k, _| if k % 2 == 0 { 1.0 } else { 0.0 });
        let r = DVector::from_fn(n, |k, _| {
            if k % 2 == 0 {
                rotor.node_z_m[k / 2]
            } else {
                1.0
            }
        });
        let mt = (t.transpose() * &mats.mass * &t)[(0, 0)];
        let mtr = (t.transpose() * &mats.mass * &r)[(0, 0)];
        let mr = (r.transpose() * &mats.mass * &r)[(0, 0)];
        let zg = mtr / mt;
        (mt, zg, mr - mt * zg * zg)
    };
    let (zi, zj) = (0.0, 0.093);
    let rigid = 1.0 / mass + (zi - zg) * (zj - zg) / jg;
    let a = all.accelerance(i, j, &[20.0])[0];
    println!(
        "mass line at 20 Hz: {a:.5} vs rigid body {rigid:.5} (m {:.1} g)",
        mass * 1e3
    );
    assert!((a.re / rigid - 1.0).abs() < 1e-3 && a.im.abs() < 1e-3 * rigid.abs());
}

#[test]
fn the_dynamic_stiffness_projects_exactly_and_its_solver_solves_it() {
    // three-branch mounts (six states): the reduced system's dynamic stiffness is the full
    // one's projection V^T D V (the mount states' terms included), and the harmonic solver
    // solves D x = b to rounding, forward, backward and synchronous, standing and at speed
    let cfg = load("etc-prototype.toml");
    let mw = three_branch_mounts();
    let model = RigModel::build_with_orings(&cfg, &[mw.clone(), mw]).unwrap();
    let sr = model.supported.as_ref().unwrap();
    let v = sr.basis.map(|x| C64::new(x, 0.0));
    for (f_hz, rpm) in [
        (700.0, 0.0),
        (-2500.0, 60e3),
        (1000.0, 60e3),
        (2500.0, 150e3),
    ] {
        let (w, speed) = (2.0 * PI * f_hz, rpm * RPM);
        let projected = v.adjoint() * sr.full.dynamic_stiffness(w, speed) * &v;
        let reduced = sr.reduced.dynamic_stiffness(w, speed);
        let err = (&reduced - &projected).norm() / projected.norm();
        assert!(
            err < 1e-9,
            "{f_hz} Hz, {rpm} rpm: projection off by {err:.1e}"
        );
        for system in [&sr.full, &sr.reduced] {
            let d = system.dynamic_stiffness(w, speed);
            let n = d.nrows();
            let b = DVector::from_fn(n, |i, _| C64::new(1.0 + i as f64, 0.5 - (i % 3) as f64));
            let mut solver = system.harmonic_solver();
            solver.factor(w, speed).unwrap();
            let mut x = b.clone();
            solver.solve(x.as_mut_slice());
            // the normwise backward error (the full system spans many decades of stiffness:
            // what partial pivoting bounds is the residual against |D| |x|)
            let backward = (&d * &x - &b).norm() / (d.norm() * x.norm() + b.norm());
            assert!(
                backward < 1e-13,
                "{n} DOFs, {f_hz} Hz: backward error {backward:.1e}"
            );
        }
    }
}

#[test]
fn supported_receptance_of_the_reduced_model_matches_the_full_one_at_speed() {
    let m = RigModel::build(&load("etc-prototype.toml")).unwrap();
    let sr = m.supported.as_ref().unwrap();
    let (a, b) = (
        m.rotor.node_at(0.0).unwrap(),
        m.rotor.node_at(0.058).unwrap(),
    );
    let freqs = [-3000.0, -800.0, 300.0, 620.0, 2200.0, 5000.0, 9000.0];
    for rpm in [0.0, 100e3] {
        let red = receptance(sr, Fidelity::Reduced, rpm * RPM, a, b, &freqs).unwrap();
        let full = receptance(sr, Fidelity::Full, rpm * RPM, a, b, &freqs).unwrap();
        for ((f, r), x) in freqs.iter().zip(&red).zip(&full) {
            assert!((r / x - 1.0).norm() < 1e-3, "{rpm} rpm, {f} Hz: {r} vs {x}");
        }
    }
}

#[test]
fn mounts_transmit_the_unbalance_force_less_the_rotor_inertia() {
    // momentum balance of everything that moves: the forces the mounts take from the case
    // balance the unbalance forces and the inertia of every mass,
    // sum F_mount = Omega^2 sum U e^{j alpha} + Omega^2 t^T M q   (t: unit translation)
    use spinrig::fem::response::UnbalanceResponse;
    use spinrig::rig::Arrangement;
    let m = RigModel::build(&load("etc-prototype.toml")).unwrap();
    let sr = m.supported.as_ref().unwrap();
    let (_, loads) = m.unbalance(Arrangement::Couple).unwrap();
    let speeds: Vec<f64> = [20e3, 37e3, 90e3, 133e3, 150e3]
        .iter()
        .map(|r| r * RPM)
        .collect();
    let mass = &sr.full.matrices.mass;
    let n = mass.nrows();
    let t = DVector::from_fn(n, |k, _| {
        if k >= sr.rotor.dof_count() || k % 2 == 0 {
            1.0
        } else {
            0.0
        }
    });
    let tm = t.transpose() * mass;
    for fidelity in [Fidelity::Full, Fidelity::Reduced] {
        let r = UnbalanceResponse::compute(sr, fidelity, &loads, &speeds).unwrap();
        for (k, &w) in speeds.iter().enumerate() {
            // rebuild the full displacement vector: shaft translations from the response, the
            // rest from a full solve (rotations and bearing masses are not in the report)
            let mut f = DVector::<C64>::zeros(n);
            for u in &loads {
                f[2 * u.node] += C64::from_polar(w * w * u.amount_kg_m, u.phase_rad);
            }
            let q = sr.full.dynamic_stiffness(w, w).lu().solve(&f).unwrap();
            let inertia: C64 = (0..n).map(|i| q[i] * tm[(0, i)]).sum::<C64>() * (w * w);
            let unbalance: C64 = f.iter().sum();
            let mounts: C64 = r.transmitted_force_n[k].iter().sum();
            let expected = unbalance + inertia;
            let err = (mounts - expected).norm() / expected.norm();
            assert!(
                err < 1e-3,
                "{fidelity:?} at {:.0} rpm: mounts {mounts} vs {expected} ({err:.1e})",
                w / RPM
            );
        }
    }
}

/// The Campbell sweep that follows branches by Newton's method gives the branches and critical
/// speeds of the sweep that decomposes the whole state matrix at every speed (the reference),
/// on the prototype's grid of `predict` and on a coarse grid where a step is 12.5 krpm.
#[test]
fn the_followed_campbell_sweep_is_the_full_one() {
    use spinrig::fem::campbell::Campbell;
    let cfg = RigConfig::parse(
        spinrig::config::DEFAULT_CONFIG,
        Path::new("etc-prototype.toml"),
    )
    .unwrap();
    let model = RigModel::build(&cfg).unwrap();
    let sr = model.supported.as_ref().unwrap();
    let max_freq_hz = cfg.analysis.campbell_max_freq_hz;
    for n in [101, 21] {
        let top = cfg.campbell_max_speed_rpm() * RPM;
        let speeds: Vec<f64> = (0..n).map(|i| top * i as f64 / (n - 1) as f64).collect();
        let full = Campbell::sweep(sr, Fidelity::Reduced, &speeds).unwrap();
        let followed =
            Campbell::sweep_tracked(sr, Fidelity::Reduced, &speeds, max_freq_hz).unwrap();
        let (a, b) = (
            full.whirl_branches(max_freq_hz),
            followed.whirl_branches(max_freq_hz),
        );
        // followed, not the fallback: the relaxation poles and the high branches are left out
        assert!(
            followed.branches.len() < full.branches.len(),
            "{n} speeds: {} of {} branches",
            followed.branches.len(),
            full.branches.len()
        );
        assert_eq!(a.len(), b.len(), "{n} speeds: branches");
        assert!(a.len() >= 8);
        let mut worst = 0.0f64;
        for ((_, x), (_, y)) in a.iter().zip(&b) {
            assert_eq!((x.kind, x.whirl), (y.kind, y.whirl));
            for (p, q) in x.eigenvalues.iter().zip(&y.eigenvalues) {
                worst = worst.max((p - q).norm() / p.norm());
            }
        }
        assert!(worst < 1e-9, "{n} speeds: poles differ by {worst:.1e}");
        let (ca, cb) = (
            full.critical_speeds(sr).unwrap(),
            followed.critical_speeds(sr).unwrap(),
        );
        assert_eq!(ca.len(), cb.len(), "{n} speeds: critical speeds");
        assert!(ca.len() >= 5);
        for (x, y) in ca.iter().zip(&cb) {
            assert_eq!((x.kind, x.whirl), (y.kind, y.whirl));
            let d = (x.speed_rad_s / y.speed_rad_s - 1.0).abs();
            assert!(
                d < 1e-8,
                "{n} speeds: {} rpm against {} rpm",
                x.speed_rpm(),
                y.speed_rpm()
            );
        }
        println!(
            "{n} speeds: {} of {} branches followed, {} reported, worst pole difference \
             {worst:.1e}, {} critical speeds",
            followed.branches.len(),
            full.branches.len(),
            b.len(),
            cb.len()
        );
    }
}
