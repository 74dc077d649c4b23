//! The candidate effects the diagnosis fits: each library effect (`effects`) with its free
//! parameters, their bounds and starting points. Pure data and mapping, no numerics.
//!
//! | candidate | fitted parameters | held fixed |
//! |---|---|---|
//! | `active_part_stiffness` | `scale` 0.3-3 (log) | |
//! | `added_mass` | `mass_g` 0.1-50 (log), `position_mm` on the shaft | |
//! | `support_temperature` | `delta_c` -20-60 (starts even in the WLF shift's log) | WLF constants (`effects`) |
//! | `support_stiffness` | `scale` 0.3-3 (log) | |
//! | `magnetic_pull` | `stiffness_n_m` 0 to 0.95 of the rig's static stability limit (`effects::magnetic_pull_limit_n_m`, 7.9e5 N/m for the default rig) | |
//! | `bearing_stiffness` | `stiffness_n_m` 1e5-1e9 (log) | |
//! | `overhung_disk` | `mass_g` 0.1-100 (log), `transverse_inertia_kg_m2` 0-1e-4, `end` (both tried, a parameter in the count) | polar inertia twice the transverse (a thin disk) |

use crate::effects::{Effect, End};
use crate::optim::Bound;

/// One fitted parameter.
#[derive(Clone, Debug)]
pub struct Parameter {
    pub name: &'static str,
    pub bound: Bound,
    /// Starting values to try (the best one is refined).
    pub starts: Vec<f64>,
}

/// A candidate: an effect of the library with the parameters fitted.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub name: &'static str,
    pub params: Vec<Parameter>,
    /// Discrete choices tried in turn (`overhung_disk`'s end).
    pub variants: Vec<End>,
    /// Parameters counted in the evidence (a discrete choice counts as one).
    pub counted_params: usize,
}

/// The share of the rig's static stability limit the magnetic pull is fitted up to.
pub const PULL_LIMIT_SHARE: f64 = 0.95;

fn p(name: &'static str, lo: f64, hi: f64, log: bool, starts: &[f64]) -> Parameter {
    Parameter {
        name,
        bound: Bound { lo, hi, log },
        starts: starts.to_vec(),
    }
}

/// Starts of `support_temperature`, -15 to 45 K: even steps of 0.2 in the logarithm of the
/// WLF shift factor, the quantity the mounts' response follows (even steps of temperature
/// were 4 K apart where a basin 2 K wide lay: O-rings 8 K warmer cost 132 and 162 on the
/// grid's 6 and 10 K, 7.5 at the basin's bottom, and the fit ended at 1 K).
fn temperature_starts() -> Vec<f64> {
    const STEP: f64 = 0.2;
    let (hi, lo) = (
        Effect::wlf_shift(-15.0).log10(),
        Effect::wlf_shift(45.0).log10(),
    );
    let n = ((hi - lo) / STEP).ceil() as usize;
    (0..=n)
        .filter_map(|i| Effect::wlf_delta_c(hi - (hi - lo) * i as f64 / n as f64))
        .collect()
}

impl Candidate {
    /// The library's candidates for a shaft `shaft_length_mm` long whose bearings' ball
    /// stiffness is `ball_stiffness_n_m` in the model (the fit starts there) and whose rotor
    /// loses its static stiffness under a magnetic pull of `pull_limit_n_m` (`None` when the
    /// pull acts on no session: the candidate is then not fitted, and its bound is moot).
    pub fn library(
        shaft_length_mm: f64,
        ball_stiffness_n_m: f64,
        pull_limit_n_m: Option<f64>,
    ) -> Vec<Candidate> {
        let l = shaft_length_mm;
        // the pull up to 0.95 of the limit: past it no model stands, and near it the
        // rotor's whirl frequencies fall towards zero
        let pull_max = PULL_LIMIT_SHARE * pull_limit_n_m.filter(|&k| k > 0.0).unwrap_or(0.0);
        let pull_starts: Vec<f64> = [0.03, 0.12, 0.3, 0.55, 0.8]
            .iter()
            .map(|f| f * pull_max)
            .collect();
        let positions: Vec<f64> = (0..9).map(|i| l * (0.02 + 0.96 * i as f64 / 8.0)).collect();
        let one = |name, params: Vec<Parameter>| Candidate {
            name,
            counted_params: params.len(),
            params,
            variants: Vec::new(),
        };
        vec![
            one(
                "active_part_stiffness",
                vec![p(
                    "scale",
                    0.3,
                    3.0,
                    true,
                    &[0.45, 0.65, 0.85, 1.0, 1.2, 1.6, 2.2],
                )],
            ),
            one(
                "added_mass",
                vec![
                    p("mass_g", 0.1, 50.0, true, &[3.0, 15.0]),
                    p("position_mm", 0.0, l, false, &positions),
                ],
            ),
            one(
                "support_temperature",
                vec![p("delta_c", -20.0, 60.0, false, &temperature_starts())],
            ),
            one(
                "support_stiffness",
                vec![p(
                    "scale",
                    0.3,
                    3.0,
                    true,
                    &[0.5, 0.7, 0.85, 1.0, 1.15, 1.35, 1.7, 2.3],
                )],
            ),
            one(
                "magnetic_pull",
                vec![p("stiffness_n_m", 0.0, pull_max, false, &pull_starts)],
            ),
            one(
                "bearing_stiffness",
                vec![p(
                    "stiffness_n_m",
                    1e5,
                    1e9,
                    true,
                    &[ball_stiffness_n_m.clamp(1e5, 1e9), 3e7, 1e7, 3e6, 1e6],
                )],
            ),
            Candidate {
                name: "overhung_disk",
                params: vec![
                    p("mass_g", 0.1, 100.0, true, &[3.0, 10.0, 30.0, 60.0]),
                    p(
                        "transverse_inertia_kg_m2",
                        0.0,
                        1e-4,
                        false,
                        &[2e-7, 1e-6, 4e-6],
                    ),
                ],
                variants: vec![End::Start, End::End],
                counted_params: 3,
            },
        ]
    }

    /// The effect at parameters `x` (in `params` order) and variant `variant`.
    pub fn effect(&self, x: &[f64], variant: Option<End>) -> Effect {
        let v = |i: usize| x.get(i).copied().unwrap_or(0.0);
        match self.name {
            "active_part_stiffness" => Effect::ActivePartStiffness { scale: v(0) },
            "added_mass" => Effect::AddedMass {
                mass_kg: v(0) * 1e-3,
                position_mm: v(1),
            },
            "support_temperature" => Effect::SupportTemperature { delta_c: v(0) },
            "support_stiffness" => Effect::SupportStiffness { scale: v(0) },
            "magnetic_pull" => Effect::MagneticPull {
                stiffness_n_m: v(0),
            },
            "bearing_stiffness" => Effect::BearingStiffness {
                stiffness_n_m: v(0),
            },
            _ => Effect::OverhungDisk {
                mass_kg: v(0) * 1e-3,
                transverse_inertia_kg_m2: v(1),
                polar_inertia_kg_m2: 2.0 * v(1),
                end: variant.unwrap_or(End::End),
            },
        }
    }

    /// Its variants, or `[None]` for a candidate that has none.
    pub fn variants_or_none(&self) -> Vec<Option<End>> {
        if self.variants.is_empty() {
            vec![None]
        } else {
            self.variants.iter().copied().map(Some).collect()
        }
    }

    /// The effect at its first start point: enough to tell which sessions' models it changes.
    pub fn probe(&self) -> Effect {
        self.effect(
            &self.start_points().first().cloned().unwrap_or_default(),
            self.variants.first().copied(),
        )
    }

    /// Every combination of start values (the Cartesian product).
    pub fn start_points(&self) -> Vec<Vec<f64>> {
        let mut out = vec![Vec::new()];
        for p in &self.params {
            out = out
                .into_iter()
                .flat_map(|v: Vec<f64>| {
                    p.starts.iter().map(move |&s| {
                        let mut w = v.clone();
                        w.push(s);
                        w
                    })
                })
                .collect();
        }
        out
    }
}
