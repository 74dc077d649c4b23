//! The embedded model of a rig: a validated rig config turned into the finite-element inputs
//! (layers, point masses, supports, unbalance planes), in SI, and meshed.

use crate::config::{ActivePartModel, MaterialSpec, RigConfig};
use crate::fem::FemError;
use crate::fem::element::{Annulus, Material};
use crate::fem::oring::ORing;
use crate::fem::response::Unbalance;
use crate::fem::rotor::{Layer, PointMass, Rotor, RotorGeometry};
use crate::fem::support::{MaxwellBranch, MaxwellWiechert, Support};
use crate::fem::supported::{ReductionOptions, SupportedRotor};
use serde::Serialize;
use std::sync::Arc;

const MM: f64 = 1e-3;
pub const RPM: f64 = 2.0 * std::f64::consts::PI / 60.0;

/// How the residual unbalance is spread over the correction planes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Arrangement {
    /// All planes at the same angle: excites translational modes.
    Static,
    /// Neighbouring planes half a turn apart: excites rocking modes.
    Couple,
}

/// The model of one rig.
#[derive(Clone, Debug)]
pub struct RigModel {
    pub config: RigConfig,
    /// The rotor as configured (supports' bearing masses not on it).
    pub rotor: Rotor,
    /// The rotor on its supports, for a config that has supports.
    pub supported: Option<SupportedRotor>,
}

fn material(m: &MaterialSpec) -> Material {
    Material {
        youngs_modulus_pa: m.youngs_modulus_pa,
        density_kg_m3: m.density_kg_m3,
        poisson_ratio: m.poisson_ratio,
        loss_factor: m.loss_factor,
    }
}

/// Maxwell-Wiechert element of one O-ring as configured.
pub fn configured_oring_element(config: &RigConfig, support: usize) -> MaxwellWiechert {
    let mw = &config.supports[support].maxwell_wiechert;
    MaxwellWiechert {
        k0_n_m: mw.k0_n_m,
        branches: mw
            .branches
            .iter()
            .map(|b| MaxwellBranch {
                stiffness_n_m: b.stiffness_n_m,
                damping_ns_m: b.damping_ns_m,
            })
            .collect(),
    }
}

/// O-ring geometry of a support for the data-driven model, if the config gives it.
pub fn oring_geometry(config: &RigConfig, support: usize) -> Option<ORing> {
    config.supports[support].oring.as_ref().map(|o| ORing {
        inner_diameter_m: o.inner_diameter_mm * MM,
        cross_section_m: o.cross_section_mm * MM,
        case_bore_m: o.case_bore_mm * MM,
        bearing_outer_diameter_m: o.bearing_outer_diameter_mm * MM,
        shore_a: o.shore_a,
    })
}

/// The geometry of a validated config (materials are known to exist).
pub fn geometry(config: &RigConfig) -> Result<RotorGeometry, FemError> {
    let mat = |name: &str| {
        config
            .materials
            .get(name)
            .map(material)
            .ok_or_else(|| FemError::Geometry(format!("unknown material '{name}'")))
    };
    let active = config.active_part.as_ref();
    let stiffened = active.filter(|a| a.model == ActivePartModel::SemiStructural);
    let mut layers = Vec::new();
    for (start, end, seg) in config.segment_spans_mm() {
        let annulus =
            Annulus::from_diameters(seg.inner_diameter_mm * MM, seg.outer_diameter_mm * MM);
        let base = mat(&seg.material)?;
        // the semi-structural model stiffens the shaft under the active part: split the
        // segment there
        let mut cuts = vec![start, end];
        if let Some(a) = stiffened {
            cuts.extend(
                [a.start_mm, a.start_mm + a.length_mm]
                    .into_iter()
                    .filter(|&z| z > start && z < end),
            );
        }
        cuts.sort_by(f64::total_cmp);
        for w in cuts.windows(2) {
            let mid = 0.5 * (w[0] + w[1]);
            let mut m = base.clone();
            if let Some(a) =
                stiffened.filter(|a| mid > a.start_mm && mid < a.start_mm + a.length_mm)
            {
                m.youngs_modulus_pa = a
                    .semi_structural_youngs_modulus_pa
                    .unwrap_or(m.youngs_modulus_pa);
            }
            layers.push(Layer {
                start_m: w[0] * MM,
                end_m: w[1] * MM,
                annulus,
                material: m,
                structural: true,
            });
        }
    }
    if let Some(a) = active {
        layers.push(Layer {
            start_m: a.start_mm * MM,
            end_m: (a.start_mm + a.length_mm) * MM,
            annulus: Annulus::from_diameters(a.inner_diameter_mm * MM, a.outer_diameter_mm * MM),
            material: mat(&a.material)?,
            structural: a.model == ActivePartModel::Structural,
        });
    }
    for s in &config.sleeves {
        layers.push(Layer {
            start_m: s.start_mm * MM,
            end_m: (s.start_mm + s.length_mm) * MM,
            annulus: Annulus::from_diameters(s.inner_diameter_mm * MM, s.outer_diameter_mm * MM),
            material: mat(&s.material)?,
            structural: false,
        });
    }
    let required_nodes_m = config
        .supports
        .iter()
        .map(|s| s.position_mm)
        .chain(config.measurement_points.iter().map(|p| p.position_mm))
        .chain(config.radial_springs.iter().map(|p| p.position_mm))
        .chain(
            config
                .unbalance
                .iter()
                .flat_map(|u| u.planes_mm.iter().copied()),
        )
        .map(|z| z * MM)
        .collect();
    Ok(RotorGeometry {
        layers,
        point_masses: config
            .point_masses
            .iter()
            .map(|p| PointMass {
                position_m: p.position_mm * MM,
                mass_kg: p.mass_kg,
                transverse_inertia_kg_m2: p.transverse_inertia_kg_m2,
                polar_inertia_kg_m2: p.polar_inertia_kg_m2,
            })
            .collect(),
        required_nodes_m,
        max_element_length_m: config.mesh.max_element_length_mm * MM,
    })
}

/// The models of the configs asked for so far, each built once: the sessions of one rig in a
/// diagnosis evaluation ask for the same candidate model.
#[derive(Default)]
pub struct Models {
    built: Vec<Arc<RigModel>>,
}

impl Models {
    /// The model of `config`: the one built before for an equal config, else a new one.
    pub fn of(&mut self, config: &RigConfig) -> Result<Arc<RigModel>, FemError> {
        if let Some(m) = self.built.iter().find(|m| m.config == *config) {
            return Ok(Arc::clone(m));
        }
        let m = Arc::new(RigModel::build(config)?);
        self.built.push(Arc::clone(&m));
        Ok(m)
    }
}

impl RigModel {
    /// Builds the model with the configured O-ring elements.
    pub fn build(config: &RigConfig) -> Result<Self, FemError> {
        let elements: Vec<MaxwellWiechert> = (0..config.supports.len())
            .map(|i| configured_oring_element(config, i))
            .collect();
        Self::build_with_orings(config, &elements)
    }

    /// Builds the model with the given per-O-ring element for each support.
    pub fn build_with_orings(
        config: &RigConfig,
        oring_elements: &[MaxwellWiechert],
    ) -> Result<Self, FemError> {
        let mut rotor = geometry(config)?.mesh()?;
        for s in &config.radial_springs {
            let node = rotor.node_at(s.position_mm * MM).ok_or_else(|| {
                FemError::Geometry(format!("no node at radial spring '{}'", s.name))
            })?;
            rotor.ground_springs.push((node, s.stiffness_n_m));
        }
        let supported = if config.is_supported() {
            let supports = config
                .supports
                .iter()
                .zip(oring_elements)
                .map(|(s, mw)| {
                    Ok(Support {
                        node: rotor.node_at(s.position_mm * MM).ok_or_else(|| {
                            FemError::Geometry(format!("no node at support '{}'", s.name))
                        })?,
                        bearing_mass_kg: s.bearing_mass_kg,
                        ball_stiffness_n_m: s.ball_stiffness_n_m,
                        mount: mw.in_parallel(f64::from(s.orings)),
                        viscous_damping_ns_m: s.viscous_damping_ns_m,
                    })
                })
                .collect::<Result<Vec<_>, FemError>>()?;
            let options = ReductionOptions {
                max_mode_freq_hz: config.analysis.reduction_max_mode_freq_hz,
            };
            Some(SupportedRotor::new(rotor.clone(), supports, options)?)
        } else {
            None
        };
        Ok(Self {
            config: config.clone(),
            rotor,
            supported,
        })
    }

    /// The rotor as hung free for a hammer test (a supported rig's bearings fixed on it).
    pub fn free_rotor(&self) -> Rotor {
        match &self.supported {
            Some(s) => s.free_rotor(),
            None => self.rotor.clone(),
        }
    }

    /// Mass of everything that spins or is hung for the hammer test, kg.
    pub fn rotor_mass_kg(&self) -> f64 {
        self.free_rotor().mass_kg()
    }

    /// Node at a configured position, mm.
    pub fn node_at_mm(&self, position_mm: f64) -> Option<usize> {
        self.rotor.node_at(position_mm * MM)
    }

    /// Residual unbalance of the configured grade, `U = m G / Omega_max`, spread equally over
    /// the planes: `(total kg m, loads)`.
    pub fn unbalance(&self, arrangement: Arrangement) -> Option<(f64, Vec<Unbalance>)> {
        let u = self.config.unbalance.as_ref()?;
        let max_speed = self.config.rig.max_speed_rpm? * RPM;
        let total = self.rotor_mass_kg() * u.balance_grade_mm_s * 1e-3 / max_speed;
        let per_plane = total / u.planes_mm.len() as f64;
        let loads = u
            .planes_mm
            .iter()
            .enumerate()
            .map(|(i, &z)| {
                let phase = match arrangement {
                    Arrangement::Static => 0.0,
                    Arrangement::Couple if i % 2 == 1 => std::f64::consts::PI,
                    Arrangement::Couple => 0.0,
                };
                self.node_at_mm(z).map(|node| Unbalance {
                    node,
                    amount_kg_m: per_plane,
                    phase_rad: phase,
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some((total, loads))
    }
}
