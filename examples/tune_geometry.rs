//! How the committed rig configs' shaft profile was chosen: a least-squares fit of the profile
//! (segment lengths and diameters, bearing positions, spacer size) to the seed's figures.
//!
//! The seed gives no shaft geometry. This fits nine profile parameters so that, with the
//! semi-structural active part at 350 GPa, the model meets: free-free bending 2957 and 5151 Hz
//! (shaft, active part, shrink-fit bearing, accelerometer), 2800 and 4350 Hz with the spacer
//! and second bearing, rotating mass 244.6 g, forward conical critical 137 krpm and first
//! flexural critical 250 krpm on the O-rings of Table 4.5. Each residual is scaled by its
//! tolerance. The supports are not tuned. Run: `cargo run --release --example tune_geometry`.

use spinrig::config::{
    ActivePartModel, ActivePartSpec, AnalysisSpec, BranchSpec, MaterialSpec, MaxwellWiechertSpec,
    MeshSection, PointMassSpec, RigConfig, RigSection, SegmentSpec, ShaftSection, SleeveSpec,
    SupportSpec,
};
use spinrig::fem::campbell::{Campbell, ModeKind, Whirl};
use spinrig::fem::modes::FreeFreeModes;
use spinrig::fem::supported::Fidelity;
use spinrig::optim::{Bound, least_squares};
use spinrig::rig::{RPM, RigModel};
use std::collections::BTreeMap;

const NAMES: [&str; 11] = [
    "left stub length",
    "left journal length",
    "left shoulder diameter",
    "left shoulder length",
    "right shoulder diameter",
    "right shoulder length",
    "right journal length",
    "right stub diameter",
    "right stub length",
    "spacer outer diameter",
    "spacer length",
];

fn seg(length_mm: f64, outer_diameter_mm: f64) -> SegmentSpec {
    SegmentSpec {
        length_mm,
        outer_diameter_mm,
        inner_diameter_mm: 0.0,
        material: "ss316l".into(),
    }
}

/// Which of the three rigs to build.
#[derive(Clone, Copy, PartialEq)]
pub enum Kind {
    FreeFree,
    FreeFreeSpacer,
    Supported,
}

pub fn config(p: &[f64], kind: Kind) -> RigConfig {
    let [ls, l0, d1, l1, d3, l3, l4, d5, l5, spacer_od, spacer_len] = [
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10],
    ];
    let segments = vec![
        seg(ls, 6.0),
        seg(l0, 7.0),
        seg(l1, d1),
        seg(25.0, 8.0),
        seg(l3, d3),
        seg(l4, 7.0),
        seg(l5, d5),
    ];
    let total: f64 = segments.iter().map(|s| s.length_mm).sum();
    let bearing_a = ls + l0 / 2.0;
    let bearing_b = ls + l0 + l1 + 25.0 + l3 + l4 / 2.0;
    let active_start = ls + l0 + l1;
    let mut materials = BTreeMap::new();
    materials.insert(
        "ss316l".into(),
        MaterialSpec {
            youngs_modulus_pa: 200e9,
            density_kg_m3: 7900.0,
            poisson_ratio: 0.28,
            loss_factor: 1e-3,
            tensile_strength_pa: None,
        },
    );
    materials.insert(
        "crovac".into(),
        MaterialSpec {
            youngs_modulus_pa: 230e9,
            density_kg_m3: 7700.0,
            poisson_ratio: 0.28,
            loss_factor: 1e-3,
            tensile_strength_pa: Some(700e6),
        },
    );
    materials.insert(
        "al1060".into(),
        MaterialSpec {
            youngs_modulus_pa: 69e9,
            density_kg_m3: 2700.0,
            poisson_ratio: 0.33,
            loss_factor: 0.0,
            tensile_strength_pa: None,
        },
    );
    let bearing = |name: &str, z: f64| PointMassSpec {
        name: name.into(),
        position_mm: z,
        mass_kg: 0.007,
        transverse_inertia_kg_m2: 2.0e-7,
        polar_inertia_kg_m2: 3.6e-7,
    };
    let accel = PointMassSpec {
        name: "accelerometer".into(),
        position_mm: total,
        mass_kg: 0.0014,
        transverse_inertia_kg_m2: 0.0,
        polar_inertia_kg_m2: 0.0,
    };
    let spacer = SleeveSpec {
        name: "spacer".into(),
        start_mm: active_start + 25.0 + 1.0,
        length_mm: spacer_len.min(l3 - 1.0),
        inner_diameter_mm: d3,
        outer_diameter_mm: spacer_od,
        material: "al1060".into(),
    };
    let support = |name: &str, z: f64| SupportSpec {
        name: name.into(),
        position_mm: z,
        orings: 2,
        bearing_mass_kg: 0.007,
        ball_stiffness_n_m: 3e8,
        viscous_damping_ns_m: 0.0,
        maxwell_wiechert: MaxwellWiechertSpec {
            k0_n_m: 2.25e5,
            branches: vec![
                BranchSpec {
                    stiffness_n_m: 1.42e6,
                    damping_ns_m: 86.47,
                },
                BranchSpec {
                    stiffness_n_m: 7.88e5,
                    damping_ns_m: 3.03e3,
                },
            ],
        },
        oring: None,
    };
    let (point_masses, sleeves, supports) = match kind {
        Kind::FreeFree => (vec![bearing("bearing_a", bearing_a), accel], vec![], vec![]),
        Kind::FreeFreeSpacer => (
            vec![
                bearing("bearing_a", bearing_a),
                bearing("bearing_b", bearing_b),
                accel,
            ],
            vec![spacer],
            vec![],
        ),
        Kind::Supported => (
            vec![],
            vec![spacer],
            vec![support("a", bearing_a), support("b", bearing_b)],
        ),
    };
    RigConfig {
        rig: RigSection {
            name: "tune".into(),
            description: String::new(),
            max_speed_rpm: Some(150_000.0),
        },
        mesh: MeshSection {
            max_element_length_mm: 1.0,
        },
        materials,
        shaft: ShaftSection { segments },
        active_part: Some(ActivePartSpec {
            model: ActivePartModel::SemiStructural,
            start_mm: active_start,
            length_mm: 25.0,
            inner_diameter_mm: 8.0,
            outer_diameter_mm: 35.0,
            material: "crovac".into(),
            semi_structural_youngs_modulus_pa: Some(350e9),
            burst_safety_factor: 1.4,
        }),
        point_masses,
        sleeves,
        supports,
        unbalance: None,
        measurement_points: vec![],
        analysis: AnalysisSpec {
            campbell_speeds: 41,
            ..Default::default()
        },
    }
}

/// `[f1, f2, f1 spacer, f2 spacer, mass g]`: the free-free rigs only (cheap).
pub fn free_free_figures(p: &[f64]) -> Option<[f64; 5]> {
    let ff = |kind| -> Option<(f64, f64, f64)> {
        let m = RigModel::build(&config(p, kind)).ok()?;
        let r = m.free_rotor();
        let f = FreeFreeModes::of(&r).ok()?;
        Some((
            *f.elastic_freqs_hz().first()?,
            *f.elastic_freqs_hz().get(1)?,
            r.mass_kg(),
        ))
    };
    let (f1, f2, _) = ff(Kind::FreeFree)?;
    let (s1, s2, spacer_mass) = ff(Kind::FreeFreeSpacer)?;
    // the rotating rotor is the spacer rig without its accelerometer
    Some([f1, f2, s1, s2, (spacer_mass - 0.0014) * 1e3])
}

/// `[f1, f2, f1 spacer, f2 spacer, mass g, conical krpm, flexural krpm]`
pub fn figures(p: &[f64]) -> Option<[f64; 7]> {
    let [f1, f2, s1, s2, mass] = free_free_figures(p)?;
    let m = RigModel::build(&config(p, Kind::Supported)).ok()?;
    let sr = m.supported.as_ref()?;
    let top = 400_000.0 * RPM;
    let speeds: Vec<f64> = (0..=32).map(|i| top * i as f64 / 32.0).collect();
    let camp = Campbell::sweep(sr, Fidelity::Reduced, &speeds).ok()?;
    let crit = camp.critical_speeds(sr).ok()?;
    // a forward branch that never meets 1X in the sweep counts by its frequency at the top
    // speed (in rpm, above the sweep), which steers the search back
    let fwd = |pred: &dyn Fn(ModeKind) -> bool| -> Option<f64> {
        crit.iter()
            .find(|c| c.whirl == Whirl::Forward && pred(c.kind))
            .map(|c| c.speed_rpm() / 1e3)
            .or_else(|| {
                camp.whirl_branches(f64::INFINITY)
                    .into_iter()
                    .find(|(_, b)| b.whirl == Whirl::Forward && pred(b.kind))
                    .map(|(_, b)| b.freq_hz().last().copied().unwrap_or(0.0) * 60.0 / 1e3)
            })
    };
    let conical = fwd(&|k| k == ModeKind::Conical)?;
    let flexural = fwd(&|k| k.is_flexural())?;
    Some([f1, f2, s1, s2, mass, conical, flexural])
}

const TARGETS: [(&str, f64, f64); 7] = [
    ("free-free f1 Hz", 2957.0, 0.02),
    ("free-free f2 Hz", 5151.0, 0.02),
    ("spacer f1 Hz", 2800.0, 0.05),
    ("spacer f2 Hz", 4350.0, 0.05),
    ("rotating mass g", 244.6, 0.02),
    ("forward conical krpm", 137.0, 0.05),
    ("first flexural krpm", 250.0, 0.10),
];

fn main() {
    let bounds = [
        (0.5, 25.0),
        (6.0, 14.0),
        (7.5, 12.0),
        (3.0, 35.0),
        (7.5, 12.0),
        (6.0, 40.0),
        (6.0, 14.0),
        (5.0, 7.0),
        (2.0, 30.0),
        (12.0, 32.0),
        (3.0, 30.0),
    ]
    .map(|(lo, hi)| Bound { lo, hi, log: false });
    // stage 1: many starts on the cheap free-free and mass targets
    let mut seed = 0x5eed_u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let scaled = |f: &[f64], n: usize| {
        nalgebra::DVector::from_iterator(
            n,
            f.iter()
                .zip(TARGETS)
                .map(|(x, (_, t, tol))| (x / t - 1.0) / tol),
        )
    };
    let mut cheap = |p: &[f64]| free_free_figures(p).map(|f| scaled(&f, 5));
    let mut stage1: Vec<_> = (0..40)
        .filter_map(|_| {
            let s: Vec<f64> = bounds
                .iter()
                .map(|b| b.lo + (b.hi - b.lo) * (0.1 + 0.8 * uniform()))
                .collect();
            least_squares(&mut cheap, &s, &bounds, 40)
        })
        .collect();
    stage1.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    for f in stage1.iter().take(6) {
        println!(
            "stage 1 cost {:.4}: {:?}",
            f.cost,
            f.params
                .iter()
                .map(|x| (x * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
    }
    // stage 2: all seven targets from the best few
    let mut residuals = |p: &[f64]| figures(p).map(|f| scaled(&f, TARGETS.len()));
    let fit = stage1
        .iter()
        .take(4)
        .filter_map(|s| least_squares(&mut residuals, &s.params, &bounds, 25))
        .inspect(|f| println!("stage 2 cost {:.4}", f.cost))
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .expect("a start point must evaluate");
    println!("cost {:.4} after {} iterations", fit.cost, fit.iterations);
    for (n, v) in NAMES.iter().zip(&fit.params) {
        println!("  {n:<24} {v:.2} mm");
    }
    if let Some(f) = figures(&fit.params) {
        for (x, (name, t, tol)) in f.iter().zip(TARGETS) {
            println!(
                "  {name:<22} {x:>9.1}  target {t:>7.1} +/- {:.0} %  ({:+.2} %)",
                tol * 100.0,
                (x / t - 1.0) * 100.0
            );
        }
    }
}
