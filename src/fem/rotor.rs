//! Rotor geometry (axial layers and point masses), its beam mesh, and the assembled matrices of
//! the free rotor.
//!
//! A rotor is described as layers along the axis: each layer is an annulus of one material
//! between two axial positions, either structural (it carries bending and shear stiffness) or
//! not (mass and rotary inertia only, like a spacer mounted with play). The shaft segments are
//! structural layers; the active part is a structural layer, a non-structural one, or a
//! non-structural one over a stiffened shaft (the semi-structural model of the seed, 3.3.3).
//! Point masses carry mass, diametral and polar inertia at one node.

use super::FemError;
use super::element::{Annulus, BeamElement, Material, Section};
use nalgebra::DMatrix;

/// Positions closer than this are the same node.
const NODE_TOLERANCE_M: f64 = 1e-9;

/// An annulus of one material between two axial positions.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    pub start_m: f64,
    pub end_m: f64,
    pub annulus: Annulus,
    pub material: Material,
    /// Whether the layer carries stiffness.
    pub structural: bool,
}

/// A rigid body at one axial position.
#[derive(Clone, Debug, PartialEq)]
pub struct PointMass {
    pub position_m: f64,
    pub mass_kg: f64,
    pub transverse_inertia_kg_m2: f64,
    pub polar_inertia_kg_m2: f64,
}

/// Everything needed to mesh a rotor.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RotorGeometry {
    pub layers: Vec<Layer>,
    pub point_masses: Vec<PointMass>,
    /// Positions that must be nodes (supports, measurement points, unbalance planes).
    pub required_nodes_m: Vec<f64>,
    pub max_element_length_m: f64,
}

/// The meshed free rotor.
#[derive(Clone, Debug)]
pub struct Rotor {
    pub node_z_m: Vec<f64>,
    /// Element `e` joins nodes `e` and `e + 1`.
    pub elements: Vec<BeamElement>,
    /// Point masses with the node they sit on.
    pub point_masses: Vec<(usize, PointMass)>,
    /// Radial springs from a node's translation to ground (N/m; negative for a magnetic pull).
    pub ground_springs: Vec<(usize, f64)>,
}

/// Real symmetric matrices of the free rotor, DOF `2 i` = translation and `2 i + 1` = rotation
/// of node `i`.
#[derive(Clone, Debug)]
pub struct RotorMatrices {
    pub mass: DMatrix<f64>,
    pub stiffness: DMatrix<f64>,
    pub gyroscopic: DMatrix<f64>,
    /// Rotating hysteretic stiffness `K''_r` (loss factor times stiffness, element by element).
    pub hysteretic: DMatrix<f64>,
}

impl RotorGeometry {
    /// Meshes the geometry: nodes at every layer end, point mass and required position, and
    /// equal elements no longer than `max_element_length_m` in between.
    pub fn mesh(&self) -> Result<Rotor, FemError> {
        if self.max_element_length_m.is_nan() || self.max_element_length_m <= 0.0 {
            return Err(FemError::Geometry(
                "maximum element length must be positive".into(),
            ));
        }
        let mut breaks: Vec<f64> = self
            .layers
            .iter()
            .flat_map(|l| [l.start_m, l.end_m])
            .chain(self.point_masses.iter().map(|p| p.position_m))
            .chain(self.required_nodes_m.iter().copied())
            .collect();
        if breaks.iter().any(|z| !z.is_finite()) {
            return Err(FemError::Geometry("non-finite axial position".into()));
        }
        breaks.sort_by(f64::total_cmp);
        breaks.dedup_by(|a, b| (*a - *b).abs() < NODE_TOLERANCE_M);
        if breaks.len() < 2 {
            return Err(FemError::Geometry("the rotor has no length".into()));
        }
        let mut node_z_m = vec![breaks[0]];
        for w in breaks.windows(2) {
            let span = w[1] - w[0];
            let n = (span / self.max_element_length_m).ceil().max(1.0) as usize;
            node_z_m.extend((1..=n).map(|i| w[0] + span * i as f64 / n as f64));
        }
        let elements = node_z_m
            .windows(2)
            .map(|w| {
                let mid = 0.5 * (w[0] + w[1]);
                Ok(BeamElement {
                    length_m: w[1] - w[0],
                    section: self.section_at(mid)?,
                })
            })
            .collect::<Result<Vec<_>, FemError>>()?;
        let rotor_nodes = Rotor {
            node_z_m,
            elements,
            point_masses: Vec::new(),
            ground_springs: Vec::new(),
        };
        let point_masses = self
            .point_masses
            .iter()
            .map(|p| {
                rotor_nodes
                    .node_at(p.position_m)
                    .map(|n| (n, p.clone()))
                    .ok_or_else(|| FemError::Geometry(format!("no node at {} m", p.position_m)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Rotor {
            point_masses,
            ..rotor_nodes
        })
    }

    /// Sums the layers that cover axial position `z_m` into one element section.
    fn section_at(&self, z_m: f64) -> Result<Section, FemError> {
        let covering: Vec<&Layer> = self
            .layers
            .iter()
            .filter(|l| l.start_m <= z_m && z_m < l.end_m)
            .collect();
        let structural: Vec<&&Layer> = covering.iter().filter(|l| l.structural).collect();
        if structural.is_empty() {
            return Err(FemError::Geometry(format!(
                "no structural layer (shaft) at {:.3} mm",
                z_m * 1e3
            )));
        }
        let ei: f64 = structural
            .iter()
            .map(|l| l.material.youngs_modulus_pa * l.annulus.second_moment_m4())
            .sum();
        let ga: f64 = structural
            .iter()
            .map(|l| l.material.shear_modulus_pa() * l.annulus.area_m2())
            .sum();
        // Shear coefficient of the envelope of the structural layers, with their
        // stiffness-weighted Poisson ratio.
        let envelope = Annulus {
            inner_radius_m: structural
                .iter()
                .map(|l| l.annulus.inner_radius_m)
                .fold(f64::INFINITY, f64::min),
            outer_radius_m: structural
                .iter()
                .map(|l| l.annulus.outer_radius_m)
                .fold(0.0, f64::max),
        };
        let weighted = |f: &dyn Fn(&Layer) -> f64| -> f64 {
            structural
                .iter()
                .map(|l| f(l) * l.material.youngs_modulus_pa * l.annulus.second_moment_m4())
                .sum::<f64>()
                / ei
        };
        let nu = weighted(&|l| l.material.poisson_ratio);
        let loss_factor = weighted(&|l| l.material.loss_factor);
        let rho_i: f64 = covering
            .iter()
            .map(|l| l.material.density_kg_m3 * l.annulus.second_moment_m4())
            .sum();
        Ok(Section {
            bending_stiffness_n_m2: ei,
            shear_stiffness_n: envelope.shear_coefficient(nu) * ga,
            mass_per_length_kg_m: covering
                .iter()
                .map(|l| l.material.density_kg_m3 * l.annulus.area_m2())
                .sum(),
            transverse_inertia_per_length_kg_m: rho_i,
            // the polar second moment of an annulus is twice its diametral one
            polar_inertia_per_length_kg_m: 2.0 * rho_i,
            loss_factor,
        })
    }
}

impl Rotor {
    pub fn node_count(&self) -> usize {
        self.node_z_m.len()
    }

    /// Number of complex DOFs (translation and rotation at every node).
    pub fn dof_count(&self) -> usize {
        2 * self.node_count()
    }

    /// The node at axial position `z_m`, if there is one.
    pub fn node_at(&self, z_m: f64) -> Option<usize> {
        self.node_z_m
            .iter()
            .position(|z| (z - z_m).abs() < 1e3 * NODE_TOLERANCE_M)
    }

    /// Total mass of elements and point masses.
    pub fn mass_kg(&self) -> f64 {
        self.elements
            .iter()
            .map(|e| e.section.mass_per_length_kg_m * e.length_m)
            .sum::<f64>()
            + self
                .point_masses
                .iter()
                .map(|(_, p)| p.mass_kg)
                .sum::<f64>()
    }

    /// A copy with extra point masses attached at existing nodes.
    pub fn with_point_masses(&self, extra: impl IntoIterator<Item = (usize, PointMass)>) -> Rotor {
        let mut r = self.clone();
        r.point_masses.extend(extra);
        r
    }

    /// Assembles mass, stiffness, gyroscopic and hysteretic matrices.
    pub fn matrices(&self) -> RotorMatrices {
        let n = self.dof_count();
        let mut mass = DMatrix::zeros(n, n);
        let mut stiffness = DMatrix::zeros(n, n);
        let mut gyroscopic = DMatrix::zeros(n, n);
        let mut hysteretic = DMatrix::zeros(n, n);
        for (e, el) in self.elements.iter().enumerate() {
            let (me, ke, ge) = (el.mass(), el.stiffness(), el.gyroscopic());
            let eta = el.section.loss_factor;
            for i in 0..4 {
                for j in 0..4 {
                    let (gi, gj) = (2 * e + i, 2 * e + j);
                    mass[(gi, gj)] += me[i][j];
                    stiffness[(gi, gj)] += ke[i][j];
                    gyroscopic[(gi, gj)] += ge[i][j];
                    hysteretic[(gi, gj)] += eta * ke[i][j];
                }
            }
        }
        for &(node, k) in &self.ground_springs {
            stiffness[(2 * node, 2 * node)] += k;
        }
        for (node, p) in &self.point_masses {
            mass[(2 * node, 2 * node)] += p.mass_kg;
            mass[(2 * node + 1, 2 * node + 1)] += p.transverse_inertia_kg_m2;
            gyroscopic[(2 * node + 1, 2 * node + 1)] += p.polar_inertia_kg_m2;
        }
        RotorMatrices {
            mass,
            stiffness,
            gyroscopic,
            hysteretic,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steel() -> Material {
        Material {
            youngs_modulus_pa: 200e9,
            density_kg_m3: 7900.0,
            poisson_ratio: 0.28,
            loss_factor: 1e-3,
        }
    }

    fn layer(start_m: f64, end_m: f64, d_in: f64, d_out: f64, structural: bool) -> Layer {
        Layer {
            start_m,
            end_m,
            annulus: Annulus::from_diameters(d_in, d_out),
            material: steel(),
            structural,
        }
    }

    #[test]
    fn mesh_puts_nodes_on_every_break_and_conserves_mass() {
        let g = RotorGeometry {
            layers: vec![
                layer(0.0, 0.030, 0.0, 0.008, true),
                layer(0.030, 0.100, 0.0, 0.010, true),
                layer(0.040, 0.065, 0.010, 0.030, false),
            ],
            point_masses: vec![PointMass {
                position_m: 0.0123,
                mass_kg: 0.007,
                transverse_inertia_kg_m2: 0.0,
                polar_inertia_kg_m2: 0.0,
            }],
            required_nodes_m: vec![0.0777],
            max_element_length_m: 0.001,
        };
        let r = g.mesh().unwrap();
        for z in [0.0, 0.030, 0.040, 0.065, 0.100, 0.0123, 0.0777] {
            assert!(r.node_at(z).is_some(), "no node at {z}");
        }
        assert!(r.elements.iter().all(|e| e.length_m <= 0.001 + 1e-12));
        let area =
            |d_in: f64, d_out: f64| std::f64::consts::PI / 4.0 * (d_out * d_out - d_in * d_in);
        let expected = 7900.0
            * (area(0.0, 0.008) * 0.030 + area(0.0, 0.010) * 0.070 + area(0.010, 0.030) * 0.025)
            + 0.007;
        assert!(
            (r.mass_kg() - expected).abs() < 1e-12,
            "{} vs {expected}",
            r.mass_kg()
        );
        // assembled mass matrix carries the same mass in rigid translation
        let m = r.matrices().mass;
        let ones =
            nalgebra::DVector::from_fn(r.dof_count(), |i, _| if i % 2 == 0 { 1.0 } else { 0.0 });
        let mt = (ones.transpose() * &m * &ones)[(0, 0)];
        assert!((mt - expected).abs() < 1e-12, "{mt} vs {expected}");
    }

    #[test]
    fn a_gap_in_the_shaft_is_an_error() {
        let g = RotorGeometry {
            layers: vec![
                layer(0.0, 0.01, 0.0, 0.008, true),
                layer(0.02, 0.03, 0.0, 0.008, true),
            ],
            max_element_length_m: 0.002,
            ..Default::default()
        };
        assert!(matches!(g.mesh(), Err(FemError::Geometry(_))));
    }
}
