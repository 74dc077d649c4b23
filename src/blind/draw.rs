//! What a blind case hides: its effect drawn at random (kind, size, place), and the true rig
//! it makes of a nominal config with the drawn nuisance.

use super::*;

pub(super) fn log_uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    (rng.range(lo.ln(), hi.ln())).exp()
}

/// An index below `n`, uniform.
pub(super) fn pick(rng: &mut Rng, n: usize) -> usize {
    (rng.uniform() * n as f64) as usize % n.max(1)
}

/// A size from `below` with probability `p_below`, else from `above`, drawn by `draw`: an
/// effect either way from the model, never next to none.
pub(super) fn either_side(
    rng: &mut Rng,
    p_below: f64,
    below: (f64, f64),
    above: (f64, f64),
    draw: fn(&mut Rng, f64, f64) -> f64,
) -> f64 {
    let (lo, hi) = if rng.chance(p_below) { below } else { above };
    draw(rng, lo, hi)
}

/// A library effect of random kind (index `kind`) and size.
pub(super) fn draw_effect(rng: &mut Rng, kind: usize, shaft_mm: f64) -> Effect {
    match kind {
        0 => Effect::ActivePartStiffness {
            scale: either_side(rng, 0.5, (0.4, 0.85), (1.2, 2.5), log_uniform),
        },
        1 => Effect::AddedMass {
            mass_kg: log_uniform(rng, 1.0, 20.0) * 1e-3,
            position_mm: rng.range(0.05, 0.95) * shaft_mm,
        },
        2 => Effect::SupportTemperature {
            delta_c: either_side(rng, 0.3, (-15.0, -3.0), (3.0, 40.0), Rng::range),
        },
        3 => Effect::SupportStiffness {
            scale: either_side(rng, 0.5, (0.6, 0.92), (1.08, 1.6), log_uniform),
        },
        4 => Effect::MagneticPull {
            stiffness_n_m: log_uniform(rng, 3e4, 4e5),
        },
        5 => Effect::BearingStiffness {
            stiffness_n_m: log_uniform(rng, 1e6, 3e7),
        },
        _ => {
            let mass_kg = log_uniform(rng, 5.0, 60.0) * 1e-3;
            let radius_m = rng.range(0.008, 0.02);
            Effect::OverhungDisk {
                mass_kg,
                transverse_inertia_kg_m2: 0.25 * mass_kg * radius_m * radius_m,
                polar_inertia_kg_m2: 0.5 * mass_kg * radius_m * radius_m,
                end: if rng.chance(0.5) {
                    End::Start
                } else {
                    End::End
                },
            }
        }
    }
}

/// The first parameter of an effect (the one the parameter error is taken on).
pub(super) fn first_parameter(e: &Effect) -> f64 {
    match *e {
        Effect::ActivePartStiffness { scale } | Effect::SupportStiffness { scale } => scale,
        Effect::AddedMass { mass_kg, .. } | Effect::OverhungDisk { mass_kg, .. } => mass_kg,
        Effect::SupportTemperature { delta_c } => delta_c,
        Effect::MagneticPull { stiffness_n_m } | Effect::BearingStiffness { stiffness_n_m } => {
            stiffness_n_m
        }
    }
}

/// The true rig of a case for a test: nominal, nuisance, hidden effect.
pub(super) fn true_config(
    nominal: &RigConfig,
    hidden: &Hidden,
    nuisance: &[f64; 4],
    test: TestKind,
) -> Result<RigConfig, BlindError> {
    let mut c = nominal.clone();
    // the drawn spread of E, density and diameters (the sensors' placement is `Realism`'s)
    for (n, rel) in NUISANCES.iter().take(3).zip(nuisance) {
        n.apply(&mut c, *rel);
    }
    for ch in &mut c.channels {
        ch.noise_rms *= nuisance[3];
    }
    let effects: Vec<&Effect> = match hidden {
        Hidden::Single(e) => vec![e],
        Hidden::Two(a, b) => vec![a, b],
        Hidden::ThinSegment { segment, thinner } => {
            if let Some(s) = c.shaft.segments.get_mut(*segment) {
                s.outer_diameter_mm *= 1.0 - thinner;
                s.inner_diameter_mm = s.inner_diameter_mm.min(0.9 * s.outer_diameter_mm);
            }
            vec![]
        }
        Hidden::None => vec![],
    };
    for e in effects {
        e.apply(&mut c, test)?;
    }
    Ok(c)
}
