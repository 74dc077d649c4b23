//! Validation of a parsed rig config: every faulty field named with its path and what is
//! wrong with it (`RigConfig::problems`), collected by a `Validator`.

use super::*;

/// The physical ranges of values a config (or `--set`) can give, `(lowest, highest, unit)`:
/// wide round bounds around every rotor this rig could be, so that no value that loads can
/// make the model or a session unbounded.
pub(crate) struct Limits {
    pub speed_rpm: (f64, f64, &'static str),
    pub sample_rate_hz: (f64, f64, &'static str),
    pub youngs_modulus_pa: (f64, f64, &'static str),
    pub density_kg_m3: (f64, f64, &'static str),
    pub element_length_mm: (f64, f64, &'static str),
    pub hold_s: (f64, f64, &'static str),
    pub display_block_s: (f64, f64, &'static str),
    /// How far the live analysis may fall behind its source before it skips blocks.
    pub analysis_lag_s: (f64, f64, &'static str),
    /// A simulated session's whole length.
    pub session_s: (f64, f64, &'static str),
    /// Lengths and diameters of the rotor's parts.
    pub dimension_mm: (f64, f64, &'static str),
}

pub(crate) const LIMITS: Limits = Limits {
    speed_rpm: (1.0, 1e6, "rpm"),
    sample_rate_hz: (100.0, 10e6, "Hz"),
    youngs_modulus_pa: (1e5, 1e13, "Pa"),
    density_kg_m3: (1.0, 1e5, "kg/m3"),
    element_length_mm: (0.01, 1000.0, "mm"),
    hold_s: (0.0, 86_400.0, "s"),
    display_block_s: (0.001, 10.0, "s"),
    analysis_lag_s: (0.05, 600.0, "s"),
    session_s: (0.0, 86_400.0, "s"),
    dimension_mm: (0.01, 10_000.0, "mm"),
};

impl RigConfig {
    /// Every problem found, in file order.
    pub fn problems(&self) -> Vec<Problem> {
        let mut v = Validator::default();
        self.check(&mut v);
        check_sessions::check(self, &mut v);
        v.problems
    }

    pub(super) fn check(&self, v: &mut Validator) {
        if self.rig.name.trim().is_empty() {
            v.add("rig.name", "must not be empty");
        }
        if let Some(s) = self.rig.max_speed_rpm {
            v.within("rig.max_speed_rpm", s, LIMITS.speed_rpm);
        } else if self.is_supported() {
            v.add(
                "rig.max_speed_rpm",
                "required for a supported rotor (it has supports)",
            );
        }
        v.within(
            "mesh.max_element_length_mm",
            self.mesh.max_element_length_mm,
            LIMITS.element_length_mm,
        );
        for (name, m) in &self.materials {
            let f = format!("materials.{name}");
            v.within(
                &format!("{f}.youngs_modulus_pa"),
                m.youngs_modulus_pa,
                LIMITS.youngs_modulus_pa,
            );
            v.within(
                &format!("{f}.density_kg_m3"),
                m.density_kg_m3,
                LIMITS.density_kg_m3,
            );
            if !(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
                v.add(
                    &format!("{f}.poisson_ratio"),
                    format!("{} is outside (-1, 0.5)", m.poisson_ratio),
                );
            }
            v.non_negative(&format!("{f}.loss_factor"), m.loss_factor);
            if let Some(s) = m.tensile_strength_pa {
                v.positive(&format!("{f}.tensile_strength_pa"), s);
            }
        }
        if self.shaft.segments.is_empty() {
            v.add("shaft.segments", "the shaft needs at least one segment");
        }
        for (i, s) in self.shaft.segments.iter().enumerate() {
            let f = format!("shaft.segments[{i}]");
            v.within(&format!("{f}.length_mm"), s.length_mm, LIMITS.dimension_mm);
            v.annulus(&f, s.inner_diameter_mm, s.outer_diameter_mm);
            v.material(&format!("{f}.material"), &s.material, &self.materials);
        }
        let length = self.shaft_length_mm();
        let elements = length / self.mesh.max_element_length_mm;
        if elements > MAX_ELEMENTS {
            v.add(
                "mesh.max_element_length_mm",
                format!(
                    "{} mm would mesh the {length} mm shaft into about {elements:.0} elements; at most {MAX_ELEMENTS} are allowed",
                    self.mesh.max_element_length_mm
                ),
            );
        }
        if let Some(a) = &self.active_part {
            v.within("active_part.length_mm", a.length_mm, LIMITS.dimension_mm);
            v.annulus("active_part", a.inner_diameter_mm, a.outer_diameter_mm);
            v.material("active_part.material", &a.material, &self.materials);
            v.span("active_part", a.start_mm, a.length_mm, length);
            self.check_seat(
                v,
                "active_part",
                a.start_mm,
                a.length_mm,
                a.inner_diameter_mm,
            );
            match (a.model, a.semi_structural_youngs_modulus_pa) {
                (ActivePartModel::SemiStructural, None) => v.add(
                    "active_part.semi_structural_youngs_modulus_pa",
                    "required with model = \"semi_structural\"",
                ),
                (_, Some(e)) => v.within(
                    "active_part.semi_structural_youngs_modulus_pa",
                    e,
                    LIMITS.youngs_modulus_pa,
                ),
                _ => {}
            }
            if a.burst_safety_factor.is_nan() || a.burst_safety_factor < 1.0 {
                v.add(
                    "active_part.burst_safety_factor",
                    format!("{} is below 1", a.burst_safety_factor),
                );
            }
        }
        v.unique(
            "point_masses",
            self.point_masses.iter().map(|p| p.name.as_str()),
        );
        for (i, p) in self.point_masses.iter().enumerate() {
            let f = format!("point_masses[{i}]");
            v.position(&format!("{f}.position_mm"), p.position_mm, length);
            v.positive(&format!("{f}.mass_kg"), p.mass_kg);
            v.non_negative(
                &format!("{f}.transverse_inertia_kg_m2"),
                p.transverse_inertia_kg_m2,
            );
            v.non_negative(&format!("{f}.polar_inertia_kg_m2"), p.polar_inertia_kg_m2);
        }
        v.unique("sleeves", self.sleeves.iter().map(|p| p.name.as_str()));
        for (i, s) in self.sleeves.iter().enumerate() {
            let f = format!("sleeves[{i}]");
            v.within(&format!("{f}.length_mm"), s.length_mm, LIMITS.dimension_mm);
            v.annulus(&f, s.inner_diameter_mm, s.outer_diameter_mm);
            v.material(&format!("{f}.material"), &s.material, &self.materials);
            v.span(&f, s.start_mm, s.length_mm, length);
            self.check_seat(v, &f, s.start_mm, s.length_mm, s.inner_diameter_mm);
        }
        if self.supports.len() == 1 {
            v.add(
                "supports",
                "a supported rotor needs at least two supports (on one it is free to rock)",
            );
        }
        v.unique("supports", self.supports.iter().map(|p| p.name.as_str()));
        v.unique(
            "radial_springs",
            self.radial_springs.iter().map(|p| p.name.as_str()),
        );
        for (i, s) in self.radial_springs.iter().enumerate() {
            let f = format!("radial_springs[{i}]");
            v.position(&format!("{f}.position_mm"), s.position_mm, length);
            if !s.stiffness_n_m.is_finite() {
                v.add(&format!("{f}.stiffness_n_m"), "must be finite");
            }
            if !self.is_supported() {
                v.add(&f, "radial springs need a supported rotor");
            }
        }
        for (i, s) in self.supports.iter().enumerate() {
            let f = format!("supports[{i}]");
            v.position(&format!("{f}.position_mm"), s.position_mm, length);
            if s.orings == 0 {
                v.add(&format!("{f}.orings"), "must be at least 1");
            }
            v.positive(&format!("{f}.bearing_mass_kg"), s.bearing_mass_kg);
            v.positive(&format!("{f}.ball_stiffness_n_m"), s.ball_stiffness_n_m);
            v.non_negative(&format!("{f}.viscous_damping_ns_m"), s.viscous_damping_ns_m);
            v.non_negative(
                &format!("{f}.maxwell_wiechert.k0_n_m"),
                s.maxwell_wiechert.k0_n_m,
            );
            for (j, b) in s.maxwell_wiechert.branches.iter().enumerate() {
                let g = format!("{f}.maxwell_wiechert.branches[{j}]");
                v.positive(&format!("{g}.stiffness_n_m"), b.stiffness_n_m);
                v.positive(&format!("{g}.damping_ns_m"), b.damping_ns_m);
            }
            if let Some(o) = &s.oring {
                let g = format!("{f}.oring");
                for (key, x) in [
                    ("inner_diameter_mm", o.inner_diameter_mm),
                    ("cross_section_mm", o.cross_section_mm),
                    ("bearing_outer_diameter_mm", o.bearing_outer_diameter_mm),
                    ("case_bore_mm", o.case_bore_mm),
                ] {
                    v.within(&format!("{g}.{key}"), x, LIMITS.dimension_mm);
                }
                if o.case_bore_mm.partial_cmp(&o.bearing_outer_diameter_mm)
                    != Some(std::cmp::Ordering::Greater)
                {
                    v.add(
                        &format!("{g}.case_bore_mm"),
                        "must be larger than bearing_outer_diameter_mm",
                    );
                }
                let gap = 0.5 * (o.case_bore_mm - o.bearing_outer_diameter_mm);
                if gap.partial_cmp(&o.cross_section_mm) != Some(std::cmp::Ordering::Less) {
                    v.add(
                        &format!("{g}.cross_section_mm"),
                        "must exceed the radial gap (no squeeze otherwise)",
                    );
                }
                if o.shore_a != 70.0 {
                    v.add(
                        &format!("{g}.shore_a"),
                        "the data-driven O-ring model has published coefficients for NBR 70 only",
                    );
                }
            }
        }
        if let Some(u) = &self.unbalance {
            v.positive("unbalance.balance_grade_mm_s", u.balance_grade_mm_s);
            if u.planes_mm.is_empty() {
                v.add("unbalance.planes_mm", "needs at least one plane");
            }
            for (i, &z) in u.planes_mm.iter().enumerate() {
                v.position(&format!("unbalance.planes_mm[{i}]"), z, length);
            }
        }
        if let Some(b) = &self.balancing {
            let planes = self.unbalance.as_ref().map_or(0, |u| u.planes_mm.len());
            if b.radius_mm.len() != planes {
                v.add(
                    "balancing.radius_mm",
                    format!(
                        "needs a radius for each of the {planes} planes of unbalance.planes_mm, got {}",
                        b.radius_mm.len()
                    ),
                );
            }
            for (i, &r) in b.radius_mm.iter().enumerate() {
                v.positive(&format!("balancing.radius_mm[{i}]"), r);
            }
            v.positive("balancing.target_grade_mm_s", b.target_grade_mm_s);
            v.positive("balancing.step_rpm", b.step_rpm);
            if let Some([lo, hi]) = b.band_rpm
                && !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo)
            {
                v.add(
                    "balancing.band_rpm",
                    format!("must be [low, high] rpm with 0 <= low < high, got [{lo}, {hi}]"),
                );
            }
        }
        v.unique(
            "measurement_points",
            self.measurement_points.iter().map(|p| p.name.as_str()),
        );
        for (i, p) in self.measurement_points.iter().enumerate() {
            v.position(
                &format!("measurement_points[{i}].position_mm"),
                p.position_mm,
                length,
            );
        }
        let a = &self.analysis;
        if let Some(s) = a.campbell_max_speed_rpm {
            v.positive("analysis.campbell_max_speed_rpm", s);
        }
        if !(2..=MAX_CAMPBELL_SPEEDS).contains(&a.campbell_speeds) {
            v.add(
                "analysis.campbell_speeds",
                format!(
                    "must be 2 to {MAX_CAMPBELL_SPEEDS}, got {}",
                    a.campbell_speeds
                ),
            );
        }
        if !(2..=MAX_UNBALANCE_SPEEDS).contains(&a.unbalance_speeds) {
            v.add(
                "analysis.unbalance_speeds",
                format!(
                    "must be 2 to {MAX_UNBALANCE_SPEEDS}, got {}",
                    a.unbalance_speeds
                ),
            );
        }
        v.positive("analysis.campbell_max_freq_hz", a.campbell_max_freq_hz);
        v.positive("analysis.free_free_max_freq_hz", a.free_free_max_freq_hz);
        let needed_hz = 2.0 * a.campbell_max_freq_hz.max(a.free_free_max_freq_hz);
        if a.reduction_max_mode_freq_hz.is_nan() || a.reduction_max_mode_freq_hz < needed_hz {
            v.add(
                "analysis.reduction_max_mode_freq_hz",
                "must be at least twice campbell_max_freq_hz and free_free_max_freq_hz (the reduced model must hold the band)",
            );
        }
    }

    /// A part mounted on the shaft must not overlap it: its bore is at least the shaft's outer
    /// diameter everywhere under it.
    fn check_seat(
        &self,
        v: &mut Validator,
        field: &str,
        start_mm: f64,
        length_mm: f64,
        bore_mm: f64,
    ) {
        let end = start_mm + length_mm;
        for (i, (s0, s1, seg)) in self.segment_spans_mm().into_iter().enumerate() {
            let overlaps = s0 < end - TOLERANCE_MM && s1 > start_mm + TOLERANCE_MM;
            if overlaps && bore_mm < seg.outer_diameter_mm - TOLERANCE_MM {
                v.add(
                    &format!("{field}.inner_diameter_mm"),
                    format!(
                        "{bore_mm} mm is smaller than the shaft under it (shaft.segments[{i}] is {} mm)",
                        seg.outer_diameter_mm
                    ),
                );
            }
        }
    }
}

#[derive(Default)]
pub(crate) struct Validator {
    problems: Vec<Problem>,
}

impl Validator {
    pub(crate) fn add(&mut self, field: &str, message: impl Into<String>) {
        self.problems.push(Problem {
            field: field.to_string(),
            message: message.into(),
        });
    }
    pub(crate) fn positive(&mut self, field: &str, x: f64) {
        if !(x.is_finite() && x > 0.0) {
            self.add(field, format!("must be positive, got {x}"));
        }
    }
    /// `x` within the physical range `(lo, hi, unit)` (`LIMITS`), ends included.
    pub(crate) fn within(&mut self, field: &str, x: f64, (lo, hi, unit): (f64, f64, &str)) {
        if !(x.is_finite() && (lo..=hi).contains(&x)) {
            self.add(
                field,
                format!("{x} is outside {lo} to {hi} {unit}, the range spinrig accepts"),
            );
        }
    }
    pub(crate) fn non_negative(&mut self, field: &str, x: f64) {
        if !(x.is_finite() && x >= 0.0) {
            self.add(field, format!("must not be negative, got {x}"));
        }
    }
    fn annulus(&mut self, field: &str, inner: f64, outer: f64) {
        self.within(
            &format!("{field}.outer_diameter_mm"),
            outer,
            LIMITS.dimension_mm,
        );
        self.non_negative(&format!("{field}.inner_diameter_mm"), inner);
        if inner >= outer {
            self.add(
                &format!("{field}.inner_diameter_mm"),
                format!("{inner} mm is not smaller than outer_diameter_mm ({outer} mm)"),
            );
        }
    }
    fn material(&mut self, field: &str, name: &str, materials: &BTreeMap<String, MaterialSpec>) {
        if !materials.contains_key(name) {
            let known: Vec<&str> = materials.keys().map(String::as_str).collect();
            self.add(
                field,
                format!("unknown material '{name}' (defined: {})", known.join(", ")),
            );
        }
    }
    fn position(&mut self, field: &str, z: f64, length: f64) {
        if !(z.is_finite() && z >= -TOLERANCE_MM && z <= length + TOLERANCE_MM) {
            self.add(
                field,
                format!("{z} mm is outside the shaft (0 to {length} mm)"),
            );
        }
    }
    fn span(&mut self, field: &str, start: f64, len: f64, length: f64) {
        self.position(&format!("{field}.start_mm"), start, length);
        if start + len > length + TOLERANCE_MM {
            self.add(
                &format!("{field}.length_mm"),
                format!(
                    "ends at {} mm, beyond the shaft's end at {length} mm",
                    start + len
                ),
            );
        }
    }
    pub(crate) fn unique<'a>(&mut self, field: &str, names: impl Iterator<Item = &'a str>) {
        let mut seen = std::collections::BTreeSet::new();
        for (i, n) in names.enumerate() {
            if n.trim().is_empty() {
                self.add(&format!("{field}[{i}].name"), "must not be empty");
            } else if !seen.insert(n) {
                self.add(
                    &format!("{field}[{i}].name"),
                    format!("'{n}' is used twice"),
                );
            }
        }
    }
}
