//! How the committed rig configs' shaft profile was chosen: a fit of the profile (segment
//! lengths and diameters, bearing B's place on its journal, the spacer) to the seed's figures.
//!
//! The seed gives no shaft geometry. This fits fourteen profile parameters so that, with the
//! semi-structural active part at 350 GPa, the model meets (each residual scaled by its
//! tolerance): free-free bending 2957 and 5151 Hz (shaft, active part, shrink-fit bearing,
//! accelerometer), 2800 and 4350 Hz with the spacer and second bearing, rotating mass 244.6 g,
//! forward conical critical 137 krpm and first flexural critical 250 krpm on the O-rings of
//! Table 4.5 (the supports are not tuned), with a shaft of about 100 mm. Stage 1 is
//! differential evolution on a 2 mm mesh with a coarse Campbell sweep; stage 2 polishes the two
//! best by Levenberg-Marquardt on the configured 1 mm mesh.
//!
//! Topology arguments: `inboard` or `outboard` (spacer between the active part and bearing B,
//! or beyond bearing B), `accel-left` or not (accelerometer at the bearing-A end or the other),
//! `seed=N`. The committed geometry came from
//! `cargo run --release --example tune_geometry -- inboard accel-left seed=3` (about 25 minutes
//! on one core) and was rounded to 0.1 mm; the outboard spacer could not reach the conical
//! critical, and with the accelerometer at the far end the spacer rig's first mode stayed low.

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

const NAMES: [&str; 14] = [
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
    "bearing B offset in journal",
    "spacer gap to active part",
    "left stub diameter",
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

/// Where the spacer and the accelerometer go.
#[derive(Clone, Copy, Debug)]
pub struct Topology {
    /// Spacer outboard of bearing B (on the right stub) instead of between the active part and
    /// bearing B.
    pub spacer_outboard: bool,
    /// Accelerometer at the left (bearing A) end instead of the right end.
    pub accel_left: bool,
}

pub fn topology() -> Topology {
    let args: Vec<String> = std::env::args().collect();
    Topology {
        spacer_outboard: args.iter().any(|a| a == "outboard"),
        accel_left: args.iter().any(|a| a == "accel-left"),
    }
}

pub fn config(p: &[f64], kind: Kind) -> RigConfig {
    config_meshed(p, kind, 1.0)
}

/// The rig with elements of at most `element_mm`.
pub fn config_meshed(p: &[f64], kind: Kind, element_mm: f64) -> RigConfig {
    let [
        ls,
        l0,
        d1,
        l1,
        d3,
        l3,
        l4,
        d5,
        l5,
        spacer_od,
        spacer_len,
        b_offset,
        gap,
        ds,
    ] = [
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13],
    ];
    let segments = vec![
        seg(ls, ds),
        seg(l0, 7.0),
        seg(l1, d1),
        seg(25.0, 8.0),
        seg(l3, d3),
        seg(l4, 7.0),
        seg(l5, d5),
    ];
    let total: f64 = segments.iter().map(|s| s.length_mm).sum();
    let topo = topology();
    let bearing_a = ls + l0 / 2.0;
    // bearing B (6 mm wide) anywhere on its journal: offset 0 at its inner end, 1 at its outer
    let bearing_b = ls + l0 + l1 + 25.0 + l3 + 3.0 + b_offset * (l4 - 6.0);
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
        position_mm: if topo.accel_left { 0.0 } else { total },
        mass_kg: 0.0014,
        transverse_inertia_kg_m2: 0.0,
        polar_inertia_kg_m2: 0.0,
    };
    let spacer = if topo.spacer_outboard {
        SleeveSpec {
            name: "spacer".into(),
            start_mm: total - l5 + 0.5,
            length_mm: spacer_len.min(l5 - 1.0),
            inner_diameter_mm: d5,
            outer_diameter_mm: spacer_od,
            material: "al1060".into(),
        }
    } else {
        SleeveSpec {
            name: "spacer".into(),
            start_mm: active_start + 25.0 + gap.min(l3 - 1.0),
            length_mm: spacer_len.min(l3 - gap.min(l3 - 1.0)),
            inner_diameter_mm: d3,
            outer_diameter_mm: spacer_od,
            material: "al1060".into(),
        }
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
            case_mass_kg: None,
        },
        mesh: MeshSection {
            max_element_length_mm: element_mm,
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
        balancing: None,
        measurement_points: vec![],
        analysis: AnalysisSpec {
            campbell_speeds: 41,
            ..Default::default()
        },
        radial_springs: vec![],
        daq: Default::default(),
        channels: vec![],
        can: None,
        test: None,
        simulator: None,
        processing: Default::default(),
        acceptance: Default::default(),
        diagnosis: Default::default(),
        daemon: Default::default(),
    }
}

/// `[f1, f2, f1 spacer, f2 spacer, mass g]`: the free-free rigs only (cheap), with elements of
/// at most `element_mm`.
pub fn free_free_figures(p: &[f64], element_mm: f64) -> Option<[f64; 5]> {
    let ff = |kind| -> Option<(f64, f64, f64)> {
        let m = RigModel::build(&config_meshed(p, kind, element_mm)).ok()?;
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

/// `[f1, f2, f1 spacer, f2 spacer, mass g, conical krpm, flexural krpm, shaft length mm]` on the
/// configured mesh.
pub fn figures(p: &[f64]) -> Option<[f64; 8]> {
    figures_meshed(p, 1.0, 32)
}

/// The figures with elements of at most `element_mm` and a Campbell sweep of `intervals`.
pub fn figures_meshed(p: &[f64], element_mm: f64, intervals: usize) -> Option<[f64; 8]> {
    let [f1, f2, s1, s2, mass] = free_free_figures(p, element_mm)?;
    let m = RigModel::build(&config_meshed(p, Kind::Supported, element_mm)).ok()?;
    let sr = m.supported.as_ref()?;
    let top = 400_000.0 * RPM;
    let speeds: Vec<f64> = (0..=intervals)
        .map(|i| top * i as f64 / intervals as f64)
        .collect();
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
    let length: f64 = m.config.shaft_length_mm();
    Some([f1, f2, s1, s2, mass, conical, flexural, length])
}

const TARGETS: [(&str, f64, f64); 8] = [
    ("free-free f1 Hz", 2957.0, 0.02),
    ("free-free f2 Hz", 5151.0, 0.02),
    ("spacer f1 Hz", 2800.0, 0.05),
    ("spacer f2 Hz", 4350.0, 0.05),
    ("rotating mass g", 244.6, 0.02),
    ("forward conical krpm", 137.0, 0.05),
    ("first flexural krpm", 250.0, 0.10),
    // FACTS.md: "a plausible profile (7 mm at the bearings, ~100 mm long)"
    ("shaft length mm", 100.0, 0.10),
];

fn main() {
    println!("{:?}", topology());
    let bounds = [
        (0.5, 25.0),
        (6.0, 14.0),
        (5.5, 12.0),
        (3.0, 35.0),
        (5.5, 12.0),
        (6.0, 40.0),
        (6.0, 14.0),
        (5.0, 7.0),
        (2.0, 30.0),
        (12.0, 34.0),
        (3.0, 35.0),
        (0.0, 1.0),
        (0.0, 5.0),
        (5.0, 7.0),
    ]
    .map(|(lo, hi)| Bound { lo, hi, log: false });
    // stage 1: differential evolution (DE/rand/1/bin) on the coarse mesh, all targets
    let mut seed = std::env::args()
        .find_map(|a| a.strip_prefix("seed=").and_then(|v| v.parse().ok()))
        .unwrap_or(0x5eed_u64);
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
    let coarse_cost = |p: &[f64]| {
        figures_meshed(p, 2.0, 16)
            .map_or(f64::INFINITY, |f| scaled(&f, TARGETS.len()).norm_squared())
    };
    let (pop, generations, cr, weight) = (50, 200, 0.9, 0.7);
    let mut members: Vec<Vec<f64>> = (0..pop)
        .map(|_| {
            bounds
                .iter()
                .map(|b| b.lo + (b.hi - b.lo) * uniform())
                .collect()
        })
        .collect();
    let mut costs: Vec<f64> = members.iter().map(|m| coarse_cost(m)).collect();
    for generation in 0..generations {
        for i in 0..pop {
            let pick = |u: &mut dyn FnMut() -> f64| ((u() * pop as f64) as usize).min(pop - 1);
            let (a, b, c) = (pick(&mut uniform), pick(&mut uniform), pick(&mut uniform));
            let forced = (uniform() * bounds.len() as f64) as usize;
            let trial: Vec<f64> = (0..bounds.len())
                .map(|k| {
                    let x = if k == forced || uniform() < cr {
                        members[a][k] + weight * (members[b][k] - members[c][k])
                    } else {
                        members[i][k]
                    };
                    x.clamp(bounds[k].lo, bounds[k].hi)
                })
                .collect();
            let ct = coarse_cost(&trial);
            if ct <= costs[i] {
                members[i] = trial;
                costs[i] = ct;
            }
        }
        if generation % 10 == 9 {
            let best = costs.iter().cloned().fold(f64::INFINITY, f64::min);
            println!("generation {}: best cost {best:.4}", generation + 1);
        }
    }
    let mut order: Vec<usize> = (0..pop).collect();
    order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
    let stage1: Vec<Vec<f64>> = order.iter().take(2).map(|&i| members[i].clone()).collect();
    for &i in order.iter().take(2) {
        println!(
            "stage 1 cost {:.4}: {:?}",
            costs[i],
            members[i]
                .iter()
                .map(|x| (x * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
    }
    // stage 2: all seven targets from the best few
    let mut residuals = |p: &[f64]| figures(p).map(|f| scaled(&f, TARGETS.len()));
    let fit = stage1
        .iter()
        .take(2)
        .filter_map(|s| least_squares(&mut residuals, s, &bounds, 15))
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
